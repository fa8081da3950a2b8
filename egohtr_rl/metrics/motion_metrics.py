"""The metrics, following WHAM's evaluation code (millimetres unless named otherwise).

- MPJPE: both sequences made pelvis-relative per frame (pelvis = mean of the hips).
- PA-MPJPE: per-frame similarity Procrustes of prediction onto ground truth.
- W-MPJPE: 100-frame segments, each aligned by one similarity fitted on its first two frames.
- WA-MPJPE: the same segments, each aligned by one similarity fitted on the whole segment.
- RTE (%): root (pelvis) path rigidly aligned over the whole sequence; mean error / GT path length.
- jitter (m/s^3): mean norm of the prediction's third difference times fps^3.
- foot skating (mm/frame): prediction's foot displacement on frames where the GT foot is still
  (moves less than ``contact_threshold_m`` per frame, WHAM's rule).
The last short segment is kept as its own segment (WHAM) or merged into the previous one (TRAM).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from egohtr_rl.metrics.align import align_to, procrustes_per_frame, umeyama

M_TO_MM = 1e3


@dataclass(frozen=True)
class MetricOptions:
    segment_frames: int = 100
    last_segment: Literal["keep", "merge"] = "keep"
    contact_threshold_m: float = 0.01


@dataclass(frozen=True)
class JointSet:
    """Index roles inside the compared joint arrays."""

    left_hip: int
    right_hip: int
    feet: tuple[int, ...]


def segments(num_frames: int, length: int, last: str) -> list[tuple[int, int]]:
    bounds = [(s, min(s + length, num_frames)) for s in range(0, num_frames, length)]
    if last == "merge" and len(bounds) > 1 and bounds[-1][1] - bounds[-1][0] < length:
        (a, _), (_, b) = bounds[-2], bounds[-1]
        bounds = bounds[:-2] + [(a, b)]
    return bounds


def joint_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-frame mean joint distance (T,), metres."""
    return np.linalg.norm(a - b, axis=-1).mean(axis=-1)


def pelvis(pos: np.ndarray, js: JointSet) -> np.ndarray:
    return 0.5 * (pos[:, js.left_hip] + pos[:, js.right_hip])


def mpjpe_frames(pred: np.ndarray, gt: np.ndarray, js: JointSet) -> np.ndarray:
    return joint_error(pred - pelvis(pred, js)[:, None], gt - pelvis(gt, js)[:, None])


def pa_mpjpe_frames(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    return joint_error(procrustes_per_frame(pred, gt), gt)


def rte_percent(pred: np.ndarray, gt: np.ndarray, js: JointSet) -> float:
    root_p, root_g = pelvis(pred, js), pelvis(gt, js)
    s, r, t = umeyama(root_p, root_g, with_scale=False)
    aligned = root_p @ r.T + t
    path = float(np.linalg.norm(np.diff(root_g, axis=0), axis=1).sum())
    if path <= 0:
        return float("nan")
    return float(np.linalg.norm(aligned - root_g, axis=1).mean() / path * 100.0)


def jitter_m_s3(pos: np.ndarray, fps: float) -> float:
    if len(pos) < 4:
        return float("nan")
    third = pos[3:] - 3 * pos[2:-1] + 3 * pos[1:-2] - pos[:-3]
    return float(np.linalg.norm(third * fps**3, axis=-1).mean())


def foot_skating_mm(pred: np.ndarray, gt: np.ndarray, js: JointSet, threshold_m: float) -> float:
    feet = list(js.feet)
    gt_step = np.linalg.norm(np.diff(gt[:, feet], axis=0), axis=-1)
    pred_step = np.linalg.norm(np.diff(pred[:, feet], axis=0), axis=-1)
    still = gt_step < threshold_m
    return float(pred_step[still].mean() * M_TO_MM) if still.any() else float("nan")


def compute_metrics(
    pred: np.ndarray, gt: np.ndarray, fps: float, js: JointSet, options: MetricOptions = MetricOptions()
) -> dict:
    """pred, gt: (T, J, 3) metres, same joints in the same order, same frame rate."""
    if pred.shape != gt.shape:
        raise ValueError(f"shapes differ: {pred.shape} vs {gt.shape}")
    per_segment = []
    w_frames, wa_frames = [], []
    for a, b in segments(len(gt), options.segment_frames, options.last_segment):
        w = joint_error(align_to(pred[a:b], gt[a:b], fit=slice(0, 2)), gt[a:b])
        wa = joint_error(align_to(pred[a:b], gt[a:b]), gt[a:b])
        w_frames.append(w)
        wa_frames.append(wa)
        per_segment.append(
            {"start": a, "stop": b, "w_mpjpe_mm": float(w.mean() * M_TO_MM), "wa_mpjpe_mm": float(wa.mean() * M_TO_MM)}
        )
    mp = mpjpe_frames(pred, gt, js)
    pa = pa_mpjpe_frames(pred, gt)
    summary = {
        "mpjpe_mm": float(mp.mean() * M_TO_MM),
        "pa_mpjpe_mm": float(pa.mean() * M_TO_MM),
        "w_mpjpe_mm": float(np.concatenate(w_frames).mean() * M_TO_MM),
        "wa_mpjpe_mm": float(np.concatenate(wa_frames).mean() * M_TO_MM),
        "rte_percent": rte_percent(pred, gt, js),
        "jitter_m_s3": jitter_m_s3(pred, fps),
        "jitter_gt_m_s3": jitter_m_s3(gt, fps),
        "foot_skating_mm": foot_skating_mm(pred, gt, js, options.contact_threshold_m),
    }
    return {
        "summary": summary,
        "segments": per_segment,
        "per_frame_mm": {
            "mpjpe": mp * M_TO_MM,
            "pa_mpjpe": pa * M_TO_MM,
            "w_mpjpe": np.concatenate(w_frames) * M_TO_MM,
        },
    }


def estimate_lag_frames(pred: np.ndarray, gt: np.ndarray, max_lag: int) -> int:
    """Integer k maximising the correlation of joint-acceleration magnitudes, pred[t + k] ~ gt[t]."""

    def acc(x):
        a = np.linalg.norm(np.diff(x, n=2, axis=0), axis=-1).mean(axis=-1)
        return (a - a.mean()) / (a.std() + 1e-12)

    ap, ag = acc(pred), acc(gt)
    best, best_k = -np.inf, 0
    for k in range(-max_lag, max_lag + 1):
        p = ap[max(k, 0) : len(ap) + min(k, 0)]
        g = ag[max(-k, 0) : len(ag) + min(-k, 0)]
        n = min(len(p), len(g))
        if n < 10:
            continue
        c = float(np.dot(p[:n], g[:n]) / n)
        if c > best:
            best, best_k = c, k
    return best_k


def apply_lag(pred: np.ndarray, gt: np.ndarray, lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Trim both so pred[t + lag] pairs with gt[t]."""
    if lag >= 0:
        p, g = pred[lag:], gt
    else:
        p, g = pred, gt[-lag:]
    n = min(len(p), len(g))
    return p[:n], g[:n]
