"""A CPU smoke run through `egohtr-rl train --smoke`, killed mid-way and resumed to the same step count."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.slow
TOTAL_STEPS = 2048


def test_killed_run_resumes_to_the_same_step_count(tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "egohtr_rl.cli", "train", str(REPO / "tasks" / "climb_box_up.toml"), "--smoke", "--out", str(run)]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 1500
    while time.time() < deadline and proc.poll() is None:
        if any(p.name.endswith("000000001024.pkl") for p in (run / "checkpoints").glob("*.pkl")):
            break
        time.sleep(1)
    assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (run / "eval.json").exists()  # killed before the end
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stderr[-2000:]
    steps = sorted(int(p.stem.split("_")[1]) for p in (run / "checkpoints").glob("step_*.pkl"))
    assert steps[-1] == TOTAL_STEPS
    rows = (run / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("env_steps") and rows[-1].startswith(str(TOTAL_STEPS))
    final = json.loads((run / "eval.json").read_text())
    assert final["env_steps"] == TOTAL_STEPS and 0.0 <= final["success_rate"] <= 1.0
    assert (run / "curve.png").is_file() and (run / "config.json").is_file()
    assert any(p.name.startswith("events.out.tfevents") for p in run.iterdir())


def test_run_without_checkpoint_is_a_clear_error(tmp_path):
    from egohtr_rl.cli import main

    (tmp_path / "config.json").write_text("{}")
    assert main(["eval", str(tmp_path)]) == 2
