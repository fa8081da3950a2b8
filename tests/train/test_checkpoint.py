"""Checkpoints are data: a saved learner state restores into a fresh one and continues identically,
only the newest are kept, and an old pickle is read only through the allowlist."""

from __future__ import annotations

import pickle

import jax
import numpy as np
import pytest

from egohtr_rl.errors import InputError
from egohtr_rl.train.checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint
from tests.test_learner import PPO, learner  # noqa: F401  (the module-scoped bandit learner fixture)


class Other:
    """Not a class a checkpoint holds."""


def test_a_saved_state_restores_and_continues_identically(learner, tmp_path):  # noqa: F811
    state = learner.init(seed=11)
    env_state = learner.reset(jax.random.split(jax.random.PRNGKey(1), PPO.num_envs))
    state, env_state, _ = learner.epoch(state, env_state)
    params = learner.inference_params(state)
    for step in (100, 200, 300):
        save_checkpoint(tmp_path, step, params, state, np.arange(3.0), {"success_rate": 0.5}, keep=2)
    assert [p.name for p in sorted((tmp_path / "checkpoints").iterdir())] == [
        "step_000000000200.msgpack",
        "step_000000000300.msgpack",
    ]
    path = latest_checkpoint(tmp_path)
    ckpt = load_checkpoint(path, learner_template=learner.init(seed=0))
    assert ckpt["step"] == 300 and ckpt["metrics"] == {"success_rate": 0.5}
    np.testing.assert_array_equal(ckpt["bin_failures"], np.arange(3.0))
    for a, b in zip(jax.tree_util.tree_leaves(params), jax.tree_util.tree_leaves(ckpt["params"]), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # the inference params alone drive the policy
    obs = {"state": np.ones((1, 2), np.float32), "privileged_state": np.ones((1, 2), np.float32)}
    act = lambda p: np.asarray(learner.make_policy(p, deterministic=True)(obs, jax.random.PRNGKey(0))[0])
    np.testing.assert_array_equal(act(ckpt["params"]), act(params))
    env_a = learner.reset(jax.random.split(jax.random.PRNGKey(5), PPO.num_envs))
    env_b = learner.reset(jax.random.split(jax.random.PRNGKey(5), PPO.num_envs))
    a, _, _ = learner.epoch(state, env_a)
    b, _, _ = learner.epoch(jax.device_put(ckpt["learner"]), env_b)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_an_old_pickled_checkpoint_is_read_through_the_allowlist(learner, tmp_path):  # noqa: F811
    state = learner.init(seed=2)
    (tmp_path / "checkpoints").mkdir()
    old = tmp_path / "checkpoints" / "step_000000000007.pkl"
    old.write_bytes(
        pickle.dumps(
            {"step": 7, "params": jax.device_get(learner.inference_params(state)), "learner": jax.device_get(state)}
        )
    )
    assert latest_checkpoint(tmp_path) == old
    assert load_checkpoint(old)["step"] == 7

    old.write_bytes(pickle.dumps({"step": 7, "params": Other()}))
    with pytest.raises(InputError, match="refusing to load .*Other"):
        load_checkpoint(old)
