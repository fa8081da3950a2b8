"""A CPU smoke run through `egohtr-rl train --smoke`, killed mid-way, stopped by a spent time budget and
resumed to the same step count with the optimiser state and wall-clock carried across, then exported;
the learner's episode statistics and epoch arithmetic."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess

import flax.serialization
import numpy as np
import pytest

from egohtr_rl.train.checkpoint import load_checkpoint
from egohtr_rl.train.learner import episode_means, episode_sums, steps_per_epoch
from egohtr_rl.train.metrics_file import read_metrics
from egohtr_rl.train.presets import SMOKE
from tests.conftest import REPO, cli
from tests.halt import halt_env, wait_stopped

TOTAL_STEPS = 2048


@pytest.mark.slow(suite_s=250)
def test_killed_run_resumes_to_the_same_step_count(tmp_path):
    run = tmp_path / "run"
    # flat ground: MJX's part (below) compiles fastest
    cmd = cli("train", str(REPO / "tasks" / "flat_cmu_01_01.toml"), "--smoke", "--out", str(run))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # the run stops itself right after its halfway checkpoint (tests/halt.py): killed there, whatever the speed
    halting = halt_env(env, TOTAL_STEPS // 2)
    proc = subprocess.Popen(cmd, env=halting, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        stopped = wait_stopped(lambda: [proc.pid], 1500, alive=lambda: proc.poll() is None)
        assert stopped == proc.pid, proc.stderr.read().decode()[-2000:] if proc.poll() is not None else "timed out"
        assert [p.name for p in (run / "checkpoints").iterdir()] == ["step_000000001024.msgpack"]
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert not (run / "eval.json").exists()  # killed before the end
    halfway = flax.serialization.msgpack_restore((run / "checkpoints" / "step_000000001024.msgpack").read_bytes())
    # a later session reads the run on MJX's JAX implementation (as a CPU run continues on a GPU): the
    # checkpoint's networks are checked against the MJX env's observation sizes, and config.json lists
    # each session's physics. Its time budget is already spent, so it starts no new epoch, makes no env
    # states (MJX's reset would compile first), stays at the checkpoint and says so, in ~16 s on this
    # CPU (an MJX training program compiles for minutes here; the MJX env's steps are tested in tests/envs)
    on_jax = cmd + ["--set", 'env.physics="jax"', "--time-budget-min", "1e-6"]
    spent = subprocess.run(on_jax, env=env, capture_output=True, text=True, timeout=1500)
    said = spent.stderr + spent.stdout
    assert spent.returncode == 0 and "time budget" in said and "MJX-JAX physics" in said, spent.stderr[-2000:]
    assert json.loads((run / "eval.json").read_text())["env_steps"] == 1024
    segments = json.loads((run / "config.json").read_text())["segments"]
    assert [(s["start_step"], s["physics"]) for s in segments] == [(0, "native"), (1024, "jax")]
    assert segments[0]["native_threads"] >= 1 and "native_threads" not in segments[-1] and segments[-1]["device"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stderr[-2000:]
    steps = sorted(int(p.stem.split("_")[1]) for p in (run / "checkpoints").iterdir())
    assert steps == [TOTAL_STEPS]  # only the newest checkpoint is kept
    rows = read_metrics(run)
    assert list(rows[0])[0] == "env_steps" and rows[-1]["env_steps"] == str(TOTAL_STEPS)
    assert all(0.0 <= float(r["nonfinite_per_step"]) <= 1.0 for r in rows[1:])  # counted once episodes end
    wall_s = [float(r["wall_s"]) for r in rows]
    assert wall_s == sorted(wall_s) and wall_s[-1] > wall_s[-2] > 0  # summed over the killed and resumed sessions
    final = json.loads((run / "eval.json").read_text())
    assert final["env_steps"] == TOTAL_STEPS and 0.0 <= final["success_rate"] <= 1.0
    assert (run / "curve.png").is_file() and (run / "config.json").is_file()
    assert any(p.name.startswith("events.out.tfevents") for p in run.iterdir())
    # Adam's moments survived the kill: its update count is that of an uninterrupted run
    ppo = SMOKE["ppo"]
    iterations = TOTAL_STEPS // (ppo["num_envs"] * ppo["unroll_length"])
    updates = iterations * ppo["num_updates_per_batch"] * ppo["num_minibatches"]
    last_path = run / "checkpoints" / f"step_{TOTAL_STEPS:012d}.msgpack"
    last = flax.serialization.msgpack_restore(last_path.read_bytes())
    assert last["format"] == "egohtr-rl checkpoint 1" and last["step"] == TOTAL_STEPS
    assert optimizer_counts(last["learner"]["optimizer_state"]) == [updates] * 2
    assert optimizer_counts(halfway["learner"]["optimizer_state"]) == [updates // 2] * 2
    assert last["bin_failures"].shape == halfway["bin_failures"].shape and np.all(last["bin_failures"] >= 0)
    assert load_checkpoint(last_path)["step"] == TOTAL_STEPS
    # the finished run exports: the ONNX file and its report appear together, parity within 1e-5
    from egohtr_rl.cli import main

    assert main(["export", str(run)]) == 0
    report = json.loads((run / "policy.onnx.json").read_text())
    assert (run / "policy.onnx").stat().st_size > 0 and report["parity_ok"] and report["parity_samples"] == 1000
    assert report["checkpoint_step"] == TOTAL_STEPS and report["latency_ms_median"] > 0
    assert not [p.name for p in run.iterdir() if p.name.startswith(".")]  # no temporary file left behind
    # the session that saved nothing is dropped from the record once a later one saves
    segments = json.loads((run / "config.json").read_text())["segments"]
    assert [(s["start_step"], s["physics"]) for s in segments] == [(0, "native"), (1024, "native")]
    # a checkpoint of other networks than the recorded configuration's: one line, exit 2, nothing written
    record = json.loads((run / "config.json").read_text())
    record["ppo"]["policy_hidden"] = [16, 16]
    (run / "config.json").write_text(json.dumps(record))
    before = {p.name: p.stat().st_mtime_ns for p in run.rglob("*")}
    other = cmd + ["--steps", str(TOTAL_STEPS + 2048), "--set", "ppo.policy_hidden=[16, 16]"]
    refused = subprocess.run(other, env=env, capture_output=True, text=True, timeout=1500)
    lines = refused.stderr.strip().splitlines()
    assert refused.returncode == 2 and "Traceback" not in refused.stderr, refused.stderr[-2000:]
    assert "the checkpoint's learner does not match this run's" in lines[-1] and "shape [" in lines[-1], lines[-1]
    assert {p.name: p.stat().st_mtime_ns for p in run.rglob("*")} == before


def optimizer_counts(tree) -> list[int]:
    """Every ``count`` in a checkpoint's optimiser state dict (Adam's update count per optax stage)."""
    if not isinstance(tree, dict):
        return []
    return [int(v) for k, v in sorted(tree.items()) if k == "count"] + [
        c for k, v in sorted(tree.items()) for c in optimizer_counts(v)
    ]


def test_episode_means_weigh_ended_episodes_only():
    import jax.numpy as jnp

    done = jnp.array([[0.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
    metrics = {
        "length": jnp.array([[3.0, 4.0], [2.0, 9.0], [7.0, 7.0]]),
        "sum_reward": jnp.array([[1.0, 8.0], [2.0, 5.0], [0.0, 0.0]]),
        "reward/contact": jnp.array([[0.5, 3.0], [1.0, 9.0], [4.0, 4.0]]),
    }
    means = episode_means(
        {k: float(v) for k, v in episode_sums({"episode_done": done, "episode_metrics": metrics}).items()}
    )
    assert means == {"episode/length": 3.0, "episode/sum_reward": 5.0, "episode/reward/contact": 4.0 / 6.0}
    assert episode_means({"episodes": 0.0, "length": 0.0, "sum_reward": 0.0}) == {}


def test_epochs_split_the_run_between_evaluations():
    from egohtr_rl.train.config import PPOConfig

    ppo = PPOConfig(num_timesteps=1_000_000, num_envs=64, num_minibatches=4, unroll_length=10, num_evals=5)
    assert steps_per_epoch(ppo) == 391  # ceil(1e6 / (4 evaluations * 640 steps per iteration))
    assert steps_per_epoch(PPOConfig(num_timesteps=640, num_envs=64, unroll_length=10, num_evals=1)) == 1


def test_run_without_checkpoint_is_a_clear_error(tmp_path):
    from egohtr_rl.cli import main

    (tmp_path / "config.json").write_text("{}")
    assert main(["eval", str(tmp_path)]) == 2


def test_budgeted_runs_evaluate_by_wall_clock():
    from egohtr_rl.train.run import evaluation_due

    # no budget: the step schedule alone
    assert not evaluation_due(100, 200, 1000, 50.0, 0.0, None, None)
    assert evaluation_due(200, 200, 1000, 50.0, 0.0, None, None) and evaluation_due(
        1000, 5000, 1000, 1.0, 0.0, None, None
    )
    # a 600 s budget with 30 evaluations: every 20 s of wall-clock, whatever the step count
    every = 600.0 / 30
    assert not evaluation_due(100, 10**9, 10**10, 119.0, 100.0, every, 600.0)
    assert evaluation_due(100, 10**9, 10**10, 120.0, 100.0, every, 600.0)
    assert evaluation_due(100, 10**9, 10**10, 600.5, 599.0, every, 600.0)  # budget spent: save the last iterations
