"""Checkpoints are data: a saved learner state restores into a fresh one and continues identically,
only the newest are kept, and an old pickle is read only through the allowlist."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys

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


def test_the_test_halt_stops_only_the_named_run_at_the_named_step(tmp_path):
    """``HALT_ENV`` (tests/halt.py): the process stops itself after that step's checkpoint of that run only."""
    from tests.halt import halt_env, wait_stopped

    code = "import sys; from egohtr_rl.train.checkpoint import halt_if_asked as h; h(sys.argv[1], 5); print('went on')"
    for halt, run, stops in (("5", "x/a", True), ("5@a", "x/a", True), ("5@b", "x/a", False), ("6", "x/a", False)):
        env = halt_env(dict(os.environ), *halt.split("@"))
        proc = subprocess.Popen([sys.executable, "-c", code, run], env=env, stdout=subprocess.PIPE, text=True)
        try:
            stopped = wait_stopped(lambda: [proc.pid], 60, alive=lambda: proc.poll() is None)
            assert (stopped == proc.pid) == stops, halt
            if not stops:
                assert proc.wait(timeout=60) == 0 and proc.stdout.read() == "went on\n"
        finally:
            proc.kill()
            proc.wait()


def test_a_result_folders_compressed_checkpoint_is_read_and_resumed_as_it_is(learner, tmp_path):  # noqa: F811
    """A committed ``step_N.msgpack.xz`` beside config.json (or its ``.part0``, ``.part1``, ...) is the
    run's checkpoint; a newer one goes to checkpoints/ and the committed file stays."""
    import lzma

    state = learner.init(seed=3)
    params = learner.inference_params(state)
    written = save_checkpoint(tmp_path / "made", 64, params, state, np.arange(2.0), {"wall_s": 5.0})
    packed = lzma.compress(written.read_bytes())
    folder = tmp_path / "result"
    folder.mkdir()
    (folder / "step_000000000064.msgpack.xz").write_bytes(packed)
    assert latest_checkpoint(folder) == folder / "step_000000000064.msgpack.xz"
    ckpt = load_checkpoint(latest_checkpoint(folder), learner_template=learner.init(seed=0))
    assert ckpt["step"] == 64 and ckpt["metrics"] == {"wall_s": 5.0}
    for a, b in zip(jax.tree_util.tree_leaves(state), jax.tree_util.tree_leaves(ckpt["learner"]), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    save_checkpoint(folder, 128, params, state, np.arange(2.0), {}, keep=1)
    assert latest_checkpoint(folder) == folder / "checkpoints" / "step_000000000128.msgpack"
    assert (folder / "step_000000000064.msgpack.xz").is_file()
    split = tmp_path / "split"  # a file too large for one commit, in parts
    split.mkdir()
    half = len(packed) // 2
    (split / "step_000000000064.msgpack.xz.part0").write_bytes(packed[:half])
    (split / "step_000000000064.msgpack.xz.part1").write_bytes(packed[half:])
    assert load_checkpoint(latest_checkpoint(split))["step"] == 64
    (split / "step_000000000064.msgpack.xz.part1").unlink()
    with pytest.raises(InputError, match=r"part0: corrupt or truncated xz checkpoint \(1 files\)"):
        load_checkpoint(latest_checkpoint(split))
