"""benchmarks/peers/mjlab_gpu.sh's chain on this CPU, with stand-ins for the GPU's nvidia-smi, mjlab's
training script and our trainer: MODE=both runs mjlab, then ours the moment it ends, in one session of
its own; each job's memory poller ends with its job; mjlab's exports are copied aside as they come;
and each job comes back as the files the CPU side reads."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import tarfile
import textwrap
from pathlib import Path

import pytest

from tests.conftest import REPO
from tests.device_stand_ins import device_stand_ins

# prints its clock (seconds since the epoch) as memory.used, so that each row says when it was written
NVIDIA_SMI = """#!/bin/bash
case "$*" in
  *name*) echo "CPU stand-in, 0 MiB, 0" ;;
  *-lms*) while :; do date +%s.%N; sleep 0.2; done ;;
  *) date +%s.%N ;;
esac
"""

# mjlab's `python -m mjlab.scripts.train`: rsl_rl's log per iteration, a checkpoint and its ONNX export
# every save interval, under --log-root/g1_tracking/RUN/
MJLAB_TRAIN = """
import sys, time
from pathlib import Path
opts = dict(a.removeprefix("--").split("=", 1) for a in sys.argv[2:] if a.startswith("--") and "=" in a)
n, save = int(opts["agent.max-iterations"]), int(opts["agent.save-interval"])
envs = int(opts["env.scene.num-envs"])
run = Path(opts["log-root"]) / "g1_tracking" / "RUN"
run.mkdir(parents=True)
for it in range(n):
    time.sleep(0.5)
    print("#" * 80)
    print(f"                        Learning iteration {it}/{n}                        ")
    print(f"                       Total steps: {(it + 1) * envs * 24}")
    print("                  Steps per second: 1000")
    print("                   Collection time: 0.100s")
    print("                     Learning time: 0.050s")
    print("                       Mean reward: 1.00")
    print("               Mean episode length: 10.00")
    print("-" * 80)
    print("                    Iteration time: 0.15s")
    print(f"                      Time elapsed: 0:00:0{it + 1}")
    sys.stdout.flush()
    if it % save == 0:
        (run / f"model_{it}.pt").write_bytes(b"pt")
        (run / "RUN.onnx").write_bytes(b"onnx %d" % it)
        time.sleep(2.5)  # the watcher takes an export once two looks a second apart agree
"""

# our `egohtr-rl train TASK --steps S --num-envs E ... --out RUN`: a run folder as train leaves it
OURS_CLI = """
import json, sys, time
from pathlib import Path
argv = sys.argv[1:]
out = Path(argv[argv.index("--out") + 1])
(out / "checkpoints").mkdir(parents=True)
started = time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime())
(out / "config.json").write_text(json.dumps({"segments": [{"start_step": 0, "started_utc": started}]}))
time.sleep(2.0)
(out / "metrics.csv").write_text("env_steps,wall_s,interval_steps_per_s,success_rate\\n0,1.0,0,0.0\\n96,2.0,48,0.5\\n")
(out / "checkpoints" / "step_000000000096.msgpack").write_bytes(b"checkpoint")
(out / "eval.json").write_text("{}")
"""


def _workspace(tmp_path: Path) -> tuple[Path, dict]:
    """A folder laid out as the device's copy of the tree (benchmarks/, tasks/, assets/ linked from the
    repository, no staging parts), the stand-ins, and the environment the script runs in."""
    work = tmp_path / "work"
    work.mkdir()
    for name in ("benchmarks", "tasks", "assets"):
        (work / name).symlink_to(REPO / name)
    bin_dir, site = device_stand_ins(tmp_path, NVIDIA_SMI)
    mjlab_site = tmp_path / "mjlab_site"
    (mjlab_site / "mjlab" / "scripts").mkdir(parents=True)
    for init in ("mjlab/__init__.py", "mjlab/scripts/__init__.py"):
        (mjlab_site / init).touch()
    (mjlab_site / "mjlab" / "scripts" / "train.py").write_text(textwrap.dedent(MJLAB_TRAIN))
    (mjlab_site / ".installed").touch()
    ours = tmp_path / "ours_cli.py"
    ours.write_text(textwrap.dedent(OURS_CLI))
    out = tmp_path / "out"
    out.mkdir()
    env = dict(
        os.environ,
        PATH=f"{bin_dir}:{os.environ['PATH']}",
        OUT=str(out),
        SITE=str(site),
        MJLAB_SITE=str(mjlab_site),
        PEER_ROOT=str(tmp_path / "peer"),
        OURS_CLI=f"{sys.executable} {ours}",
    )
    return work, env


@pytest.fixture
def workspace(tmp_path):
    """``_workspace``; afterwards the chain's process group is killed if a failing run left it going."""
    work, env = _workspace(tmp_path)
    yield work, env
    pid_file = Path(env["PEER_ROOT"]) / "pid"
    if pid_file.is_file():
        try:
            os.killpg(int(pid_file.read_text()), signal.SIGKILL)  # setsid: the chain leads its own group
        except ProcessLookupError:
            pass


def _run(work: Path, env: dict, **options) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["bash", "benchmarks/peers/mjlab_gpu.sh"],
        cwd=work,
        env=env | {k: str(v) for k, v in options.items()},
        capture_output=True,
        text=True,
        timeout=240,
    )


def _memory_rows(job: Path) -> list[float]:
    return [float(line) for line in (job / "gpu_mem.csv").read_text().split()]


@pytest.mark.slow(suite_s=30)
def test_both_run_back_to_back_in_one_session_and_each_job_comes_back(workspace, tmp_path):
    work, env = workspace
    done = _run(work, env, MODE="both", ENVS=4, STEPS=384, SNAPSHOTS=2, WAIT_S=200, CALL_LIMIT_S=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "the training ended" in done.stdout
    out = Path(env["OUT"])
    assert sorted(p.name for p in out.iterdir()) == [
        "peer-mjlab_4.tar",
        "peer-ours_4.tar",
        "run-0.tar",
        "snapshots-0.tar",
    ]
    assert done.stdout.count("peak GPU memory.used above idle: ") == 2  # a job each, as they come back
    peer = Path(env["PEER_ROOT"])
    mjlab_job, ours_job = peer / "mjlab_4", peer / "ours_4"
    # 4 iterations of 4 envs x 24 steps; a checkpoint every 2: the exports at iterations 0 and 2
    with open(mjlab_job / "snapshots" / "index.csv") as f:
        snapshots = list(csv.DictReader(f))
    assert [row["iteration"] for row in snapshots] == ["0", "2"]
    assert all((mjlab_job / "snapshots" / row["file"]).is_file() for row in snapshots)
    assert [float(row["elapsed_s"]) for row in snapshots] == sorted(float(row["elapsed_s"]) for row in snapshots)
    launch = {j.name: json.loads((j / "launch.json").read_text()) for j in (mjlab_job, ours_job)}
    assert launch["mjlab_4"]["system"] == "mjlab" and launch["ours_4"]["system"] == "ours"
    assert launch["ours_4"]["steps_budget"] == 384 and "--num-envs 4" in launch["ours_4"]["command"]
    assert (mjlab_job / "exit_code").read_text().strip() == "0" == (ours_job / "exit_code").read_text().strip()
    # ours started once mjlab ended, and mjlab's memory record stopped before ours began
    ours_launch = float((ours_job / "launch_s").read_text())
    mjlab_rows, ours_rows = _memory_rows(mjlab_job), _memory_rows(ours_job)
    assert float((mjlab_job / "launch_s").read_text()) < max(mjlab_rows) < ours_launch
    assert len(mjlab_rows) > 10 and min(ours_rows) < ours_launch < max(ours_rows)
    # what the CPU side unpacks: each job's records without its exports or checkpoints
    with tarfile.open(out / "peer-mjlab_4.tar") as tar:
        names = tar.getnames()
    assert "mjlab_4/rows.json" in names and "mjlab_4/gpu_mem.csv" in names
    assert not any(n.endswith((".onnx", ".pt")) for n in names)
    rows = json.loads((mjlab_job / "rows.json").read_text())
    assert [r["iteration"] for r in rows] == [0, 1, 2, 3] and rows[-1]["env_steps"] == 384
    with tarfile.open(out / "run-0.tar") as tar:
        assert "step_000000000096.msgpack.xz" in [Path(n).name for n in tar.getnames()]
    # nothing of the session is left running
    left = subprocess.run(["pgrep", "-f", str(tmp_path)], capture_output=True, text=True).stdout.split()
    assert left == []
    # a later call finds the ended chain and sends both again
    for f in out.iterdir():
        f.unlink()
    again = _run(work, env, MODE="wait", WAIT_S=5)
    assert again.returncode == 0 and "the training ended" in again.stdout
    assert {"peer-mjlab_4.tar", "peer-ours_4.tar"} <= {p.name for p in out.iterdir()}


def test_a_mode_it_does_not_know_and_a_machine_without_a_chain(workspace):
    work, env = workspace
    bogus = _run(work, env, MODE="mjlabs")
    assert bogus.returncode == 2 and "MODE must be mjlab, ours, both or wait, not mjlabs" in bogus.stdout
    fresh = _run(work, env, MODE="wait", WAIT_S=1)
    assert fresh.returncode == 1 and "no training started on this machine" in fresh.stdout
