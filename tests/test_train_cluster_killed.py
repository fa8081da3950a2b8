"""The queue on a real three-node Ray cluster on loopback, one of whose workers is killed mid-run: the
run resumes from its checkpoint on a retry, the other trains once, and the table has the rows and keys a
local queue writes."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from egohtr_rl.runner.results import RunResult
from tests.conftest import cli
from tests.queue_helpers import gone, run_processes, starts, write_task

# A checkpoint halfway: the run is stopped (SIGSTOP) once it is written, so it cannot end before its
# worker is killed, and a second half of 32 PPO iterations leaves the polling loop time to see it.
CLUSTER_STEPS = 4096
CLUSTER_EVALS = 3  # at 0, 2048 and 4096 steps
# One run per worker node: one is killed and retried, the other trains once beside it.
NAMES = ("a", "b")


def _checkpoint_steps(run_dir: Path) -> list[int]:
    return sorted(int(p.name.split("_")[1].split(".")[0]) for p in (run_dir / "checkpoints").glob("step_*"))


def _mid_run(out: Path) -> tuple[str, int] | None:
    """A run past its first checkpoint after step 0 and not finished, and the pid of its Ray worker."""
    for name in NAMES:
        run_dir = out / name
        if (run_dir / "eval.json").exists() or not (run_dir / "checkpoints").is_dir():
            continue
        if any(0 < s < CLUSTER_STEPS for s in _checkpoint_steps(run_dir)):
            pid = re.findall(r"Ray worker pid (\d+)", (run_dir / "log.txt").read_text())[-1]
            return name, int(pid)
    return None


def _stopped_mid_run(out: Path) -> tuple[str, int, int] | None:
    """A run seen mid-way (``_mid_run``) and then stopped (SIGSTOP), so that it cannot finish before its
    worker is killed: its name, its worker's pid and its own pid. None if it ended in between (it is then
    let go on)."""
    seen = _mid_run(out)
    if seen is None:
        return None
    name, worker_pid = seen
    children = run_processes(out / name)
    if len(children) != 1:
        return None
    (child,) = children
    try:
        os.kill(child, signal.SIGSTOP)
    except ProcessLookupError:
        return None
    if (out / name / "eval.json").exists() or not Path(f"/proc/{child}").exists():
        if Path(f"/proc/{child}").exists():
            os.kill(child, signal.SIGCONT)
        return None
    return name, worker_pid, child


@pytest.mark.slow(suite_s=250)
def test_cluster_queue_survives_a_killed_worker(tmp_path, ray_cluster):
    tasks = [str(write_task(tmp_path / f"{n}.toml", n)) for n in NAMES]  # one clip: one set of compiled programs
    out, store = tmp_path / "queue", tmp_path / "store"
    cmd = cli("train", *tasks, "--smoke", "--steps", str(CLUSTER_STEPS), "--set", f"ppo.num_evals={CLUSTER_EVALS}")
    cmd += ["--out", str(out), "--store", str(store), "--ray-address", ray_cluster.address, "--gpus-per-run", "0"]
    log = open(tmp_path / "driver.log", "w")
    t0 = time.time()
    proc = subprocess.Popen(cmd + ["--max-retries", "2"], env=ray_cluster.env, stdout=log, stderr=subprocess.STDOUT)
    try:
        victim = None
        while victim is None and proc.poll() is None and time.time() - t0 < 1200:
            victim = _stopped_mid_run(out)
            time.sleep(0.2)
        assert victim is not None, (tmp_path / "driver.log").read_text()[-3000:]
        name, worker_pid, child = victim
        killed_at = _checkpoint_steps(out / name)[-1]
        assert 0 < killed_at < CLUSTER_STEPS and not (out / name / "eval.json").exists()
        os.kill(worker_pid, signal.SIGKILL)  # the Ray worker running the task; its (stopped) run dies with it
        assert gone({child}, 10.0)
        assert proc.wait(timeout=1500) == 0, (tmp_path / "driver.log").read_text()[-3000:]
    finally:
        if proc.poll() is None:
            proc.kill()
    driver = (tmp_path / "driver.log").read_text()
    print(f"cluster queue: {time.time() - t0:.0f} s for {len(NAMES)} runs of {CLUSTER_STEPS} env steps, {name} killed")
    assert "Ray cluster at 127.0.0.1:" in driver and "3 nodes; each run asks for 1 CPU, 0 GPU" in driver
    # the killed run started twice and its second start resumed from the checkpoint it had written
    sessions = starts(out / name)
    assert len(sessions) == 2 and all("Ray worker pid" in s for s in sessions)
    after = (out / name / "log.txt").read_text().split(sessions[1])[1]
    resumed = re.search(r"resuming from checkpoint step_\d+\.\w+ at ([\d,]+) env steps", after)
    assert resumed and int(resumed.group(1).replace(",", "")) >= killed_at > 0
    summary = json.loads((out / "results.json").read_text())
    nodes = {n for n in re.findall(r"^  (\S+/[0-9a-f]{8}) \(", driver, re.M)}
    assert len(nodes) == 3
    for row in summary["tasks"]:
        final = json.loads((out / row["task"] / "eval.json").read_text())
        assert row["env_steps"] == final["env_steps"] == CLUSTER_STEPS and row["node"] in nodes
        steps = [int(r["env_steps"]) for r in csv.DictReader(open(out / row["task"] / "metrics.csv"))]
        assert steps == sorted(set(steps)) and steps[-1] == CLUSTER_STEPS  # no repeated curve rows
        if row["task"] != name:
            assert len(starts(out / row["task"])) == 1  # trained once
    # the rows a local queue writes (runner.results.RunResult, test_train_queue.py), in queue order
    assert [r["task"] for r in summary["tasks"]] == list(NAMES) and summary["pending"] == []
    fields = sorted(f.name for f in dataclasses.fields(RunResult))
    assert all(sorted(r) == fields for r in summary["tasks"])
    assert sorted(p.name for p in (store / "runs").iterdir()) == [f"{n}.{e}" for n in NAMES for e in ("csv", "json")]
