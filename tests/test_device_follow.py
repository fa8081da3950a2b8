"""benchmarks/main_job_gpu.sh's `wait` on this CPU, with a stand-in nvidia-smi and a stand-in training
process: following a run stops before the device call's limit, whatever WAIT_S asks for, and the run
comes back either way (benchmarks/device_env.sh's follow_pid)."""

from __future__ import annotations

import lzma
import os
import signal
import subprocess
import tarfile
from pathlib import Path

import pytest

from tests.conftest import REPO
from tests.device_stand_ins import device_stand_ins


@pytest.fixture
def job(tmp_path):
    """A device tree (benchmarks/ linked), a main job's folder as `start` leaves it with a training
    process that runs on (`sleep`, in a session of its own), and the environment the script runs in."""
    work = tmp_path / "work"
    work.mkdir()
    (work / "benchmarks").symlink_to(REPO / "benchmarks")
    bin_dir, site = device_stand_ins(tmp_path, '#!/bin/bash\necho "CPU stand-in, 0 MiB, 0"\n')
    root = tmp_path / "main_job"
    (root / "run" / "checkpoints").mkdir(parents=True)
    (root / "run" / "config.json").write_text("{}")
    (root / "run" / "metrics.csv").write_text("env_steps,wall_s,steps_per_s,x,success_rate,y,z\n96,2.0,48,0,0.5,0,0\n")
    (root / "run" / "checkpoints" / "step_000000000096.msgpack").write_bytes(b"checkpoint")
    (root / "train.log").write_text("training\n")
    training = subprocess.Popen(["sleep", "300"], start_new_session=True)
    (root / "pid").write_text(str(training.pid))
    out = tmp_path / "out"
    out.mkdir()
    path = f"{bin_dir}:{os.environ['PATH']}"
    env = dict(os.environ, PATH=path, OUT=str(out), SITE=str(site), MAIN_JOB_ROOT=str(root))
    yield work, env, training
    if training.poll() is None:
        os.killpg(training.pid, signal.SIGKILL)
    training.wait()


def _wait(work: Path, env: dict, **options) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["bash", "benchmarks/main_job_gpu.sh"],
        cwd=work,
        env=env | {"MODE": "wait"} | {k: str(v) for k, v in options.items()},
        capture_output=True,
        text=True,
        timeout=120,  # WAIT_S below asks for 560 s: only the call limit ends the follow sooner
    )


def _sent(out: Path) -> list[str]:
    with tarfile.open(out / "main_job.tar") as tar:
        return sorted(tar.getnames())


@pytest.mark.slow(suite_s=12)
def test_wait_stops_before_the_call_limit_and_sends_the_run_back(job):
    work, env, training = job
    done = _wait(work, env, WAIT_S=560, CALL_LIMIT_S=55)  # 45 s of it are kept for sending
    assert done.returncode == 0, done.stdout + done.stderr
    assert "train.py still running after" in done.stdout
    assert training.poll() is None, "following must not stop the training"
    out = Path(env["OUT"])
    assert "run/config.json" in _sent(out)
    with tarfile.open(out / "main_job.tar") as tar:  # the newest checkpoint, xz'd beside the records
        checkpoint = tar.extractfile("./run/step_000000000096.msgpack.xz").read()
    assert lzma.decompress(checkpoint) == b"checkpoint"
    assert (out / "metrics.csv").read_text().startswith("env_steps,")


@pytest.mark.slow(suite_s=6)
def test_wait_returns_when_the_training_ends(job):
    work, env, training = job
    os.killpg(training.pid, signal.SIGTERM)
    training.wait()
    done = _wait(work, env, WAIT_S=560)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "train.py ended" in done.stdout
    assert "run/metrics.csv" in _sent(Path(env["OUT"]))
