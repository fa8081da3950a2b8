"""The training wrapper: finished episodes take the reset pool's states in order, failures enter the
start distribution once per PPO iteration (at ``begin_iteration``), not at every step."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egohtr_rl.envs.config import EnvConfig, TerminationConfig
from egohtr_rl.envs.sampling import SamplingConfig, bin_failure_counts, update_failures
from egohtr_rl.envs.setup import make_env
from egohtr_rl.envs.wrappers import AdaptiveStartWrapper
from egohtr_rl.tasks import load_task
from tests.conftest import REPO

pytestmark = pytest.mark.slow
N = 4


@pytest.fixture(scope="module")
def wrapped():
    # a negative anchor threshold ends every episode at its first step
    cfg = EnvConfig(
        terminations=TerminationConfig(anchor_height_m=-1.0),
        # one frame per bin: an episode that ends at its first step ends in the bin after its start's
        sampling=SamplingConfig(reset_pool_fraction=1.0, bin_s=0.02),
        physics="native",  # the wrapper's bookkeeping, not MJX, is under test
    )
    env = make_env(load_task(REPO / "tasks" / "flat_cmu_01_01.toml"), cfg)
    w = AdaptiveStartWrapper(env)
    return w, jax.jit(w.reset), jax.jit(w.begin_iteration), jax.jit(w.step)


def test_ended_episodes_take_the_pool_in_order_and_failures_wait_for_the_iteration(wrapped):
    w, reset, begin, step = wrapped
    assert w.pool_size(N) == N
    s = begin(reset(jax.random.split(jax.random.PRNGKey(0), N)))
    pool = jax.device_get(s.info["pool"])
    failures0 = np.asarray(s.info["bin_failures"])
    zeros = jnp.zeros((N, 29))
    s1 = step(s, zeros)
    assert np.asarray(s1.done).all()
    np.testing.assert_array_equal(np.asarray(s1.info["frame"]), pool["info"]["frame"])  # envs 0..3 took entries 0..3
    np.testing.assert_allclose(np.asarray(s1.pipeline_state.qpos), pool["pipeline_state"].qpos)
    assert int(s1.info["pool_next"]) == N
    s2 = step(s1, zeros)  # more resets than the pool holds: entries again, each with a fresh RNG
    np.testing.assert_array_equal(np.asarray(s2.info["frame"]), pool["info"]["frame"])
    assert not np.array_equal(np.asarray(s2.info["rng"]), pool["info"]["rng"])
    # failures are counted per bin, but the distribution has not moved during the iteration
    np.testing.assert_array_equal(np.asarray(s2.info["bin_failures"]), failures0)
    counts = np.asarray(s2.info["bin_fail_counts"])
    ended_bins = np.asarray(w.tenv.frame_bins)[
        np.concatenate([np.asarray(s.info["frame"]) + 1, pool["info"]["frame"] + 1])
    ]
    np.testing.assert_allclose(
        counts, np.asarray(bin_failure_counts(jnp.asarray(ended_bins), jnp.ones(2 * N, bool), w.tenv.num_bins))
    )
    s3 = begin(s2)
    expected = update_failures(jnp.asarray(failures0), jnp.asarray(counts), w.tenv.cfg.sampling)
    np.testing.assert_allclose(np.asarray(s3.info["bin_failures"]), np.asarray(expected), rtol=1e-6)
    assert int(s3.info["pool_next"]) == 0 and not np.asarray(s3.info["bin_fail_counts"]).any()


def test_failures_can_be_charged_to_the_bin_an_episode_started_in(wrapped):
    """With one frame per bin, an episode that ends at its first step ends in the bin after the one it
    started in: ``failure_bin = "start"`` counts it for the start's bin, the default for the end's
    ("both" is charged_failure_counts', tested in test_rewards_sampling)."""
    counts = {}
    for where in ("end", "start"):
        if where == "end":
            w, reset, begin, step = wrapped
        else:
            cfg = dataclasses.replace(w.tenv.cfg, sampling=dataclasses.replace(w.tenv.cfg.sampling, failure_bin=where))
            w = AdaptiveStartWrapper(make_env(load_task(REPO / "tasks" / "flat_cmu_01_01.toml"), cfg))
            reset, begin, step = jax.jit(w.reset), jax.jit(w.begin_iteration), jax.jit(w.step)
        s = begin(reset(jax.random.split(jax.random.PRNGKey(1), N)))
        s1 = step(s, jnp.zeros((N, 29)))
        start = np.asarray(s.info["start_frame"])
        frame_bins = np.asarray(w.tenv.frame_bins)
        at_start = np.bincount(frame_bins[start], minlength=w.tenv.num_bins)
        at_end = np.bincount(frame_bins[start + 1], minlength=w.tenv.num_bins)
        expected = {"start": at_start, "end": at_end}[where]
        np.testing.assert_allclose(np.asarray(s1.info["bin_fail_counts"]), expected)
        counts[where] = expected
    assert not np.array_equal(counts["end"], counts["start"])


def test_an_unknown_failure_bin_is_an_error_naming_the_field():
    from egohtr_rl.envs.sampling import SamplingError, check_sampling

    with pytest.raises(
        SamplingError, match=r"env.sampling.failure_bin: expected one of 'end', 'start', 'both', got 'middle'"
    ):
        check_sampling(SamplingConfig(failure_bin="middle"))


def test_first_frame_share_one_starts_every_episode_at_the_first_valid_frame(wrapped):
    """``first_frame_share = 1`` puts the first episodes and the whole reset pool at the clip's first
    valid start frame (the noisy evaluation's); the default draws them from the bins (one frame each)."""
    w, reset, begin, _ = wrapped
    s = begin(reset(jax.random.split(jax.random.PRNGKey(2), N)))
    assert len(set(np.asarray(s.info["pool"]["info"]["start_frame"]).tolist())) > 1
    cfg = dataclasses.replace(w.tenv.cfg, sampling=dataclasses.replace(w.tenv.cfg.sampling, first_frame_share=1.0))
    w1 = AdaptiveStartWrapper(make_env(load_task(REPO / "tasks" / "flat_cmu_01_01.toml"), cfg))
    s1 = jax.jit(w1.begin_iteration)(jax.jit(w1.reset)(jax.random.split(jax.random.PRNGKey(2), N)))
    first = int(np.argmax(np.asarray(w1.tenv.valid_start)))
    assert (np.asarray(s1.info["start_frame"]) == first).all()
    assert (np.asarray(s1.info["pool"]["info"]["start_frame"]) == first).all()


def test_a_first_frame_share_outside_0_1_is_an_error_naming_the_field():
    from egohtr_rl.envs.sampling import SamplingError, check_sampling

    with pytest.raises(SamplingError, match=r"env.sampling.first_frame_share: expected a share in \[0, 1\], got -0.1"):
        check_sampling(SamplingConfig(first_frame_share=-0.1))
