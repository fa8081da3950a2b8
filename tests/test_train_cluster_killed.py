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
from tests.halt import halt_env, wait_stopped
from tests.queue_helpers import gone, run_processes, starts, write_task
from tests.ray_cluster import LocalRayCluster

CLUSTER_STEPS = 4096
CLUSTER_EVALS = 3  # at 0, 2048 and 4096 steps
# One run per worker node: one is killed and retried, the other trains once beside it.
NAMES = ("a", "b")
# Run a stops itself right after its halfway checkpoint (tests/halt.py): its worker is killed there.
VICTIM, KILLED_AT = "a", 2048


@pytest.fixture(scope="module")
def ray_cluster():
    """The conftest's cluster, its nodes told to halt run a at its halfway checkpoint."""
    with LocalRayCluster(head_cpus=0, workers=(1, 1), env=halt_env({}, KILLED_AT, VICTIM)) as cluster:
        yield cluster


def _checkpoint_steps(run_dir: Path) -> list[int]:
    return sorted(int(p.name.split("_")[1].split(".")[0]) for p in (run_dir / "checkpoints").glob("step_*"))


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
        child = wait_stopped(lambda: run_processes(out / VICTIM), 1200, alive=lambda: proc.poll() is None)
        assert child is not None, (tmp_path / "driver.log").read_text()[-3000:]
        name = VICTIM
        worker_pid = int(re.findall(r"Ray worker pid (\d+)", (out / name / "log.txt").read_text())[-1])
        killed_at = _checkpoint_steps(out / name)[-1]
        assert killed_at == KILLED_AT and not (out / name / "eval.json").exists()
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
