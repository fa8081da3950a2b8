"""``train --init-from``: a new run starts from another run's checkpoint (its learner state, step and
failure counts) under its own task options, records that checkpoint, and resumes from its own later."""

from __future__ import annotations

import hashlib
import json

import flax.serialization
import numpy as np
import pytest

from egohtr_rl.errors import InputError
from egohtr_rl.train.checkpoint import latest_checkpoint
from egohtr_rl.train.config import load_run_config
from egohtr_rl.train.presets import SMOKE, merge
from egohtr_rl.train.run import train
from tests.conftest import REPO

pytestmark = pytest.mark.slow(suite_s=70)
FLAT = REPO / "tasks" / "flat_cmu_01_01.toml"
ITERATION = SMOKE["ppo"]["num_envs"] * SMOKE["ppo"]["unroll_length"]  # env steps of one PPO iteration


def config(steps: int, **env):
    return load_run_config(FLAT, merge(SMOKE, {"ppo": {"num_timesteps": steps, "num_evals": 1}, "env": env}))


def updates(run_dir) -> list[int]:
    """The Adam update counts in the run's newest checkpoint, read from its msgpack data as it is."""
    raw = flax.serialization.msgpack_restore(latest_checkpoint(run_dir).read_bytes())
    found = []

    def walk(node):
        for key, value in node.items():
            if isinstance(value, dict):
                walk(value)
            elif key == "count":
                found.append(int(np.asarray(value)))

    walk(raw["learner"]["optimizer_state"])
    return found


def test_a_run_goes_on_from_another_runs_checkpoint_with_its_own_options(tmp_path):
    first = config(ITERATION)
    train(first, tmp_path / "a", progress=False)
    source = latest_checkpoint(tmp_path / "a")
    per_iteration = updates(tmp_path / "a")
    assert min(per_iteration) > 0

    tuned = config(2 * ITERATION, terminations={"foot_pos_xy_m": 0.3})
    train(tuned, tmp_path / "b", progress=False, init_from=source)
    record = json.loads((tmp_path / "b" / "config.json").read_text())
    assert record["init_from"] == {
        "path": str(source.resolve()),  # outside the project: as given, absolute
        "sha256": hashlib.sha256(source.read_bytes()).hexdigest(),
        "step": ITERATION,
    }
    assert record["env"]["terminations"]["foot_pos_xy_m"] == 0.3
    assert record["segments"][0]["start_step"] == ITERATION
    # one iteration on top of the source's: its optimiser went on from there, not from a fresh start
    assert updates(tmp_path / "b") == [2 * n for n in per_iteration]
    rows = (tmp_path / "b" / "metrics.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].startswith(f"{2 * ITERATION},")  # no evaluation at the source's step

    # a later session goes on from the run's own checkpoint, not --init-from's again, and keeps the record
    # (its step goal is reached: it trains nothing, so no second compilation)
    train(tuned, tmp_path / "b", progress=False, init_from=source)
    again = json.loads((tmp_path / "b" / "config.json").read_text())
    assert again["init_from"] == record["init_from"]
    assert [s["start_step"] for s in again["segments"]] == [ITERATION, 2 * ITERATION]
    assert updates(tmp_path / "b") == [2 * n for n in per_iteration]


def test_a_missing_init_checkpoint_is_an_error_naming_it(tmp_path):
    missing = tmp_path / "nowhere" / "step_000000000192.msgpack"
    with pytest.raises(InputError, match="the checkpoint given by --init-from is missing") as err:
        train(config(ITERATION), tmp_path / "c", progress=False, init_from=missing)
    assert str(missing) in str(err.value)
