"""Every metric on constructed cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from egohtr_rl.metrics.motion_metrics import (
    JointSet,
    MetricOptions,
    apply_lag,
    compute_metrics,
    estimate_lag_frames,
    jitter_m_s3,
    segments,
)
from egohtr_rl.motion.rotations import axis_angle_matrix

JS = JointSet(left_hip=0, right_hip=1, feet=(2, 3))
FPS = 30.0


@pytest.fixture(scope="module")
def gt():
    """A walking skeleton of 12 joints: hips at 0/1, feet at 2/3, random limbs, moving along x."""
    rng = np.random.default_rng(0)
    t = np.arange(250) / FPS
    rest = rng.normal(size=(12, 3)) * 0.3
    rest[0], rest[1] = [0, 0.1, 0.9], [0, -0.1, 0.9]
    wobble = 0.05 * np.sin(2 * np.pi * t)[:, None, None] * rng.normal(size=(1, 12, 3))
    return rest[None] + wobble + np.stack([0.8 * t, 0 * t, 0 * t], -1)[:, None]


def metrics(pred, gt, **kw):
    return compute_metrics(pred, gt, FPS, JS, MetricOptions(**kw))["summary"]


def test_identical_is_zero(gt):
    s = metrics(gt, gt)
    for k in ("mpjpe_mm", "pa_mpjpe_mm", "w_mpjpe_mm", "wa_mpjpe_mm", "rte_percent"):
        assert s[k] == pytest.approx(0.0, abs=1e-6)


def test_pure_translation_is_removed_by_every_alignment(gt):
    s = metrics(gt + [0.5, -0.2, 0.1], gt)
    for k in ("mpjpe_mm", "pa_mpjpe_mm", "w_mpjpe_mm", "wa_mpjpe_mm", "rte_percent"):
        assert s[k] == pytest.approx(0.0, abs=1e-6)


def test_pure_rotation_counts_only_in_pelvis_aligned_mpjpe(gt):
    rot = axis_angle_matrix([0, 0, 1], np.deg2rad(30))
    pred = gt @ rot.T
    s = metrics(pred, gt)
    rel = gt - 0.5 * (gt[:, :1] + gt[:, 1:2])
    expected = np.linalg.norm(rel @ rot.T - rel, axis=-1).mean() * 1e3
    assert s["mpjpe_mm"] == pytest.approx(expected, rel=1e-9)
    for k in ("pa_mpjpe_mm", "w_mpjpe_mm", "wa_mpjpe_mm", "rte_percent"):
        assert s[k] == pytest.approx(0.0, abs=1e-6)


def test_scaled_copy(gt):
    s = metrics(1.1 * gt, gt)
    rel = gt - 0.5 * (gt[:, :1] + gt[:, 1:2])
    assert s["mpjpe_mm"] == pytest.approx(0.1 * np.linalg.norm(rel, axis=-1).mean() * 1e3, rel=1e-9)
    for k in ("pa_mpjpe_mm", "w_mpjpe_mm", "wa_mpjpe_mm"):
        assert s[k] == pytest.approx(0.0, abs=1e-6)
    assert s["rte_percent"] > 0  # RTE's alignment is rigid: a scaled path stays wrong


def test_noise_of_known_sigma():
    """i.i.d. noise sigma per axis on a still pose: WA-MPJPE ~ E|n| = 2 sigma sqrt(2/pi) (Maxwell mean)."""
    rng = np.random.default_rng(1)
    gt = np.tile(rng.normal(size=(1, 200, 3)), (400, 1, 1))
    sigma = 0.01
    pred = gt + rng.normal(scale=sigma, size=gt.shape)
    s = compute_metrics(pred, gt, FPS, JointSet(0, 1, (2, 3)))["summary"]
    assert s["wa_mpjpe_mm"] == pytest.approx(2 * sigma * np.sqrt(2 / np.pi) * 1e3, rel=0.02)
    # pelvis-aligned: each joint's noise minus the hip mean's -> variance 1.5 sigma^2 per axis
    assert s["mpjpe_mm"] == pytest.approx(2 * sigma * np.sqrt(1.5) * np.sqrt(2 / np.pi) * 1e3, rel=0.03)


def test_rte_known_offset():
    t = np.arange(100) / FPS
    gt = np.zeros((100, 4, 3))
    gt[:, :, 0] = t[:, None]  # 3.3 m straight line
    pred = gt.copy()
    pred[:, :, 1] += 0.05 * (-1.0) ** np.arange(100)[:, None]  # zig-zag 5 cm either side
    s = metrics(pred, gt)
    path = t[-1]
    # no rigid motion reduces a symmetric zig-zag: every frame stays 0.05 m off
    assert s["rte_percent"] == pytest.approx(0.05 / path * 100, rel=1e-3)


def test_jitter_of_a_cubic():
    t = np.arange(60) / FPS
    pos = np.zeros((60, 1, 3))
    pos[:, 0, 0] = 2.0 * t**3  # third derivative 12 m/s^3
    assert jitter_m_s3(pos, FPS) == pytest.approx(12.0, rel=1e-6)


def test_foot_skating_only_on_still_gt_frames():
    gt = np.zeros((50, 4, 3))
    gt[25:, 3, 0] = np.arange(25) * 0.05  # right foot swings in the second half
    pred = gt.copy()
    pred[:, 2, 0] += np.arange(50) * 0.002  # left foot slides 2 mm per frame
    s = metrics(pred, gt)
    # still GT steps: 49 left + 25 right (up to frame 25); the prediction slides on the 49 left ones
    assert s["foot_skating_mm"] == pytest.approx(2.0 * 49 / 74, rel=1e-6)


def test_known_lag_is_recovered():
    rng = np.random.default_rng(2)
    base = np.cumsum(np.cumsum(rng.normal(size=(400, 5, 3)), axis=0), axis=0) * 1e-4
    lag = 7
    pred = base[lag:]  # pred[t] = base[t + lag]; gt[t] = base[t]
    gt = base[:-lag]
    assert estimate_lag_frames(pred, gt, max_lag=20) == -lag
    p, g = apply_lag(pred, gt, -lag)
    np.testing.assert_allclose(p, g)


def test_short_last_segment_keep_vs_merge(gt):
    assert segments(250, 100, "keep") == [(0, 100), (100, 200), (200, 250)]
    assert segments(250, 100, "merge") == [(0, 100), (100, 250)]
    assert segments(200, 100, "merge") == [(0, 100), (100, 200)]
    rng = np.random.default_rng(3)
    pred = gt + rng.normal(scale=0.01, size=gt.shape)
    keep = compute_metrics(pred, gt, FPS, JS, MetricOptions(last_segment="keep"))
    merge = compute_metrics(pred, gt, FPS, JS, MetricOptions(last_segment="merge"))
    assert len(keep["segments"]) == 3 and len(merge["segments"]) == 2
    assert keep["summary"]["w_mpjpe_mm"] != merge["summary"]["w_mpjpe_mm"]
    assert keep["summary"]["mpjpe_mm"] == merge["summary"]["mpjpe_mm"]
