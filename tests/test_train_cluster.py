"""`egohtr-rl train TASK... --ray-address`: a real three-node Ray cluster on loopback (a head that
schedules and two 1-CPU workers): a run asking for a GPU it lacks, the storage check on every node, a run
failing on its input (not retried), and a Ctrl-C on the driver. A worker killed mid-run:
test_train_cluster_killed.py."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import DEMO, cli
from tests.queue_helpers import gone, run_processes, starts, write_task


@pytest.mark.slow(suite_s=20)
def test_a_run_asking_for_a_gpu_is_refused_by_a_cpu_only_cluster(tmp_path, ray_cluster):
    task = write_task(tmp_path / "a.toml", "a")
    out = tmp_path / "q"
    cmd = cli("train", str(task), "--smoke", "--out", str(out), "--ray-address", ray_cluster.address)
    done = subprocess.run(
        cmd + ["--gpus-per-run", "1"], cwd=tmp_path, env=ray_cluster.env, capture_output=True, text=True, timeout=300
    )
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr[-3000:]
    assert "field '--gpus-per-run': no node of the Ray cluster at 127.0.0.1:" in lines[0]
    assert "asking for 1 GPU and 1 CPU" in lines[0] and lines[0].count(" 0 GPU") == 3  # the three nodes named
    assert sorted(tmp_path.iterdir()) == [task]  # nothing written: no --out, no log, nothing in the cwd


@pytest.mark.slow(suite_s=20)
def test_every_node_must_read_the_runs_inputs(tmp_path, ray_cluster):
    """The storage check's probes run on each node that can hold a run; a file one node cannot read is
    named with that node, and the sentinels are cleaned up either way."""
    script = f"""
import sys
from pathlib import Path
from egohtr_rl.errors import InputError
from egohtr_rl.runner.cluster import RayOptions, check_shared, connect
cluster = connect(RayOptions({ray_cluster.address!r}, gpus_per_run=0))
print(len(cluster.nodes), len(cluster.run_nodes()))
out = Path({str(tmp_path)!r})
check_shared(cluster, out, [Path({str(DEMO / "flat_cmu_01_01_g1.npz")!r})])
print("shared")
try:
    check_shared(cluster, out, [out / "missing.npz"])
except InputError as err:
    print(err)
"""
    done = subprocess.run(
        [sys.executable, "-c", script], env=ray_cluster.env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.strip().splitlines()
    assert lines[0] == "3 2" and lines[1] == "shared"
    assert re.fullmatch(
        rf"{re.escape(str(tmp_path / 'missing.npz'))}: not readable on node \S+/[0-9a-f]{{8}} \([\d.]+\): "
        r"every node needs the task files and their inputs at the same path",
        lines[2],
    ), lines[2]
    assert list(tmp_path.iterdir()) == []  # the sentinel and the nodes' answers removed


@pytest.mark.slow(suite_s=20)
def test_a_cluster_run_failing_on_its_input_is_not_retried(tmp_path, ray_cluster):
    (tmp_path / "broken.obj").write_text("not a mesh\n")  # read by the run on its node, not by the driver
    task = write_task(tmp_path / "d.toml", "d", mesh="broken.obj")
    out = tmp_path / "q"
    cmd = cli("train", str(task), "--smoke", "--out", str(out), "--ray-address", ray_cluster.address)
    cmd += ["--gpus-per-run", "0", "--max-retries", "2"]
    done = subprocess.run(cmd, env=ray_cluster.env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 1, done.stderr[-3000:]
    assert re.search(
        r"runs failed: d \(on node \S+/[0-9a-f]{8}: exit 2: egohtr-rl train: error: "
        + re.escape(f"{tmp_path / 'broken.obj'}: field 'faces': the mesh is empty)"),
        done.stderr,
    ), done.stderr[-3000:]
    assert len(starts(out / "d")) == 1  # not retried
    assert json.loads((out / "results.json").read_text()) == {"tasks": [], "pending": ["d"]}


# Runs that cannot end before the Ctrl-C (a smoke run steps MuJoCo's C physics and ends its 2048 steps in
# seconds), so that a driver which missed the signal cannot pass for one that handled it by exiting 0 once
# they end; the budget stops them should the test fail.
ENDLESS_STEPS = 100_000_000
ENDLESS_BUDGET_MIN = 20


def _worker_pids(run_dir: Path) -> set[int]:
    return {int(p) for p in re.findall(r"Ray worker pid (\d+)", (run_dir / "log.txt").read_text())}


def _start_as_from_a_terminal(cmd: list[str], **kwargs) -> subprocess.Popen:
    """``Popen`` with SIGINT at its default in the child, as a shell in a terminal starts a command. A test
    session started in the background (``pytest &``, nohup, a CI runner) has SIGINT ignored, a child
    inherits that, and Python then never turns a Ctrl-C into KeyboardInterrupt: the driver would go on
    and exit 0 once its runs end. A handler (unlike SIG_IGN) is reset to the default at exec."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(cmd, **kwargs)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _ignores_sigint(pid: int) -> bool:
    ignored = next(line for line in Path(f"/proc/{pid}/status").read_text().splitlines() if line.startswith("SigIgn"))
    return bool(int(ignored.split()[1], 16) & (1 << (signal.SIGINT - 1)))


@pytest.mark.slow(suite_s=20)
def test_ctrl_c_on_the_driver_cancels_the_clusters_runs(tmp_path, ray_cluster):
    tasks = [str(write_task(tmp_path / f"{n}.toml", n)) for n in "ef"]
    out = tmp_path / "q"
    cmd = cli("train", *tasks, "--smoke", "--steps", str(ENDLESS_STEPS), "--time-budget-min", str(ENDLESS_BUDGET_MIN))
    cmd += ["--out", str(out), "--ray-address", ray_cluster.address, "--gpus-per-run", "0"]
    log = open(tmp_path / "driver.log", "w")
    proc = _start_as_from_a_terminal(cmd, env=ray_cluster.env, stdout=log, stderr=subprocess.STDOUT)
    try:
        assert not _ignores_sigint(proc.pid)
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None and not all(run_processes(out / n) for n in "ef"):
            time.sleep(0.2)
        children = run_processes(out / "e") | run_processes(out / "f")
        assert len(children) == 2, (tmp_path / "driver.log").read_text()[-3000:]
        workers = _worker_pids(out / "e") | _worker_pids(out / "f")
        assert len(workers) == 2
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=120) == 130, (tmp_path / "driver.log").read_text()[-3000:]
    finally:
        if proc.poll() is None:
            proc.kill()
    driver = (tmp_path / "driver.log").read_text()
    assert "cancelled 2 runs on the cluster" in driver and "interrupted" in driver.splitlines()
    # nothing goes on training without its queue: the runs and the Ray workers that ran them are gone,
    # and no retry starts them again
    assert gone(children | workers, 30.0)
    time.sleep(3.0)
    assert not run_processes(out / "e") | run_processes(out / "f")
    for n in "ef":
        assert len(starts(out / n)) == 1 and not (out / n / "eval.json").exists()
    assert json.loads((out / "results.json").read_text()) == {"tasks": [], "pending": ["e", "f"]}
