"""Reward terms against hand-computed values, the contact reward, and the start-frame distribution."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egohtr_rl.envs import rewards as R
from egohtr_rl.envs.sampling import (
    SamplingConfig,
    bin_bounds,
    bin_failure_counts,
    bin_of_frames,
    bin_probabilities,
    sample_frames,
    update_failures,
    with_first_frame_share,
)


def test_exp_rewards_match_hand_values():
    assert float(R.reward_anchor_pos(jnp.array([0.1, 0.0, 0.0]), jnp.zeros(3), 0.3)) == pytest.approx(
        np.exp(-0.01 / 0.09)
    )
    assert float(R.reward_anchor_ori(jnp.array(0.2), 0.4)) == pytest.approx(np.exp(-0.04 / 0.16))
    body = jnp.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]])
    assert float(R.reward_body_pos(body, jnp.zeros((2, 3)), 0.3)) == pytest.approx(np.exp(-(0.09 / 2) / 0.09))
    assert float(R.reward_body_ori(jnp.array([0.4, 0.0]), 0.4)) == pytest.approx(np.exp(-0.08 / 0.16))
    assert float(R.reward_body_vel(jnp.ones((2, 3)), jnp.zeros((2, 3)), 1.0)) == pytest.approx(np.exp(-3.0))
    assert float(R.penalty_action_rate(jnp.array([1.0, 2.0]), jnp.array([0.0, 0.0]))) == pytest.approx(5.0)
    assert float(
        R.penalty_joint_limit(jnp.array([-2.0, 0.5, 3.0]), jnp.array([-1.0] * 3), jnp.array([1.0] * 3))
    ) == pytest.approx(3.0)


def test_contact_reward_hovering_vs_loaded():
    ref = jnp.array([1.0, 0.0])  # left foot should be on the ground, right in swing
    loaded_correct = jnp.array([1.0, 0.0])
    hovering = jnp.array([0.0, 0.0])  # left foot over its target without load
    both_loaded = jnp.array([1.0, 1.0])
    assert float(R.reward_contact(ref, loaded_correct)) == 1.0
    assert float(R.reward_contact(ref, hovering)) == 0.5
    assert float(R.reward_contact(ref, both_loaded)) == 0.5
    assert float(R.reward_contact(ref, jnp.array([0.0, 1.0]))) == 0.0
    # a partial window: loaded for 2 of 3 steps
    assert float(R.reward_contact(jnp.array([1.0, 1.0]), jnp.array([2 / 3, 2 / 3]))) == pytest.approx(2 / 3)


def test_bins_floor_and_validity():
    assert bin_of_frames(120, 50.0, 1.0).tolist() == [0] * 50 + [1] * 50 + [2] * 20
    start, length = bin_bounds(bin_of_frames(120, 50.0, 1.0))
    assert start.tolist() == [0, 50, 100] and length.tolist() == [50, 50, 20]
    valid = jnp.array([True, True, False, True])
    p = bin_probabilities(jnp.zeros(4), valid, 0.1)
    np.testing.assert_allclose(np.asarray(p), [1 / 3, 1 / 3, 0, 1 / 3], atol=1e-6)  # no failures: uniform on valid
    p = bin_probabilities(jnp.array([0.0, 3.0, 5.0, 1.0]), valid, 0.2)
    # invalid bin 2 ignored; p = 0.8 * [0, .75, 0, .25] + 0.2 / 3 on valid bins
    np.testing.assert_allclose(np.asarray(p), [0.2 / 3, 0.6 + 0.2 / 3, 0.0, 0.2 + 0.2 / 3], atol=1e-6)


def test_floor_weight_does_not_depend_on_batch_size():
    cfg = SamplingConfig(smoothing=1.0, kernel=(1.0,))
    valid = jnp.ones(4, bool)
    for n in (8, 800):
        bins = jnp.zeros(n, jnp.int32)  # every failure in bin 0
        failures = update_failures(jnp.zeros(4), bin_failure_counts(bins, jnp.ones(n, bool), 4), cfg)
        p = np.asarray(bin_probabilities(failures, valid, 0.1))
        np.testing.assert_allclose(p, [0.9 + 0.025, 0.025, 0.025, 0.025], atol=1e-6)


def test_failure_update_spreads_backwards_and_smooths():
    cfg = SamplingConfig(smoothing=0.5, kernel=(0.5, 0.3, 0.2))
    counts = bin_failure_counts(jnp.array([3, 3, 1]), jnp.array([True, False, False]), 4)
    np.testing.assert_allclose(np.asarray(counts), [0, 0, 0, 1])
    f = update_failures(jnp.ones(4), counts, cfg)
    np.testing.assert_allclose(np.asarray(f), 0.5 * np.ones(4) + 0.5 * np.array([0.0, 0.2, 0.3, 0.5]), atol=1e-6)


@pytest.mark.parametrize("failure_bin", ["end", "start", "both"])
def test_failures_are_charged_where_the_option_says(failure_bin):
    """Three episodes, two of them failed: (start bin 0, end bin 2), (1, 3) failed; (0, 1) timed out."""
    from egohtr_rl.envs.sampling import charged_failure_counts

    start, end = jnp.array([0, 1, 0]), jnp.array([2, 3, 1])
    failed = jnp.array([True, True, False])
    counts = np.asarray(charged_failure_counts(start, end, failed, 4, failure_bin))
    expected = {"end": [0, 0, 1, 1], "start": [1, 1, 0, 0], "both": [0.5, 0.5, 0.5, 0.5]}[failure_bin]
    np.testing.assert_allclose(counts, expected)


def test_failure_memory_is_counted_in_iterations():
    """One iteration of failures in bin 3, then k iterations failing in bin 1 only: bin 3's estimate
    has decayed by (1 - a)^k and bin 1's has grown to 1 - (1 - a)^k of its count."""
    alpha, k = 0.1, 10
    cfg = SamplingConfig(smoothing=alpha, kernel=(1.0,))
    f = update_failures(jnp.zeros(4), jnp.array([0.0, 0.0, 0.0, 50.0]), cfg)
    for _ in range(k):
        f = update_failures(f, jnp.array([0.0, 50.0, 0.0, 0.0]), cfg)
    keep = (1 - alpha) ** k
    np.testing.assert_allclose(np.asarray(f), [0.0, 50.0 * (1 - keep), 0.0, 50.0 * alpha * keep], rtol=1e-5)
    p = np.asarray(bin_probabilities(f, jnp.ones(4, bool), 0.1))
    assert p[1] > 0.8 and p[3] < 0.1  # the new failures dominate after ~1/alpha iterations


def test_sampled_frames_follow_the_distribution_and_skip_invalid_frames():
    fps, n_frames = 50.0, 200
    bins = bin_of_frames(n_frames, fps, 1.0)
    start = jnp.array([np.flatnonzero(bins == b)[0] for b in range(4)])
    length = jnp.array([(bins == b).sum() for b in range(4)])
    valid = np.ones(n_frames, bool)
    valid[100:110] = False  # an interpenetrating stretch at the start of bin 2
    probs = jnp.array([0.1, 0.2, 0.3, 0.4])
    frames = np.asarray(sample_frames(jax.random.PRNGKey(0), probs, start, length, jnp.asarray(valid), 20000))
    hist = np.bincount(bins[frames], minlength=4) / len(frames)
    np.testing.assert_allclose(hist, [0.1, 0.2, 0.3, 0.4], atol=0.015)
    assert valid[frames].all()


def test_first_frame_share_replaces_that_share_of_the_draws_and_leaves_the_rest():
    frames = jnp.full(40000, 50, jnp.int32)
    out = np.asarray(with_first_frame_share(jax.random.PRNGKey(3), frames, 7, 0.25))
    assert set(np.unique(out)) == {7, 50}
    assert abs((out == 7).mean() - 0.25) < 0.01  # binomial sd 0.0022
    assert (np.asarray(with_first_frame_share(jax.random.PRNGKey(3), frames, 7, 0.0)) == 50).all()
    assert (np.asarray(with_first_frame_share(jax.random.PRNGKey(3), frames, 7, 1.0)) == 7).all()


def test_undesired_contacts_count_bodies_not_points_and_exempt_reference_touches():
    # geoms 0-1 belong to penalised body 0, geom 2 to body 1, geom 3 (a foot) and 4 (terrain) to none
    geom_body = jnp.array([0, 0, 1, -1, -1])
    contact_geom = jnp.array([[0, 4], [1, 4], [0, 4], [2, 4], [3, 4], [2, 4]])
    dist = jnp.array([-0.01, -0.002, -0.03, 0.01, -0.02, 0.02])  # body 0: three points; body 1: none active
    no_touch = jnp.zeros(2, bool)
    assert int(R.undesired_body_count(contact_geom, dist, geom_body, no_touch)) == 1
    assert int(R.undesired_body_count(contact_geom, dist, geom_body, jnp.array([True, False]))) == 0
    dist_both = dist.at[3].set(-0.001)
    assert int(R.undesired_body_count(contact_geom, dist_both, geom_body, no_touch)) == 2
    assert int(R.undesired_body_count(contact_geom, dist_both, geom_body, jnp.array([False, True]))) == 1
