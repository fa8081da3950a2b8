"""Reference root-position noise: i.i.d. per frame (the paper) or temporally correlated drift.

The offset moves the whole reference body set, as an error in a reconstruction's global root would;
body linear velocities are recomputed from the noisy positions.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Literal

import numpy as np

from egohtr_rl.motion.types import RobotMotion


def iid_offsets(num_frames: int, sigma_m: float, rng: np.random.Generator) -> np.ndarray:
    """(T, 3) independent Gaussian offsets, std ``sigma_m`` per axis."""
    return rng.normal(scale=sigma_m, size=(num_frames, 3))


def drift_offsets(
    num_frames: int, sigma_m: float, corr_time_s: float, fps: float, rng: np.random.Generator
) -> np.ndarray:
    """(T, 3) stationary AR(1) (discretised Ornstein-Uhlenbeck) offsets: std ``sigma_m`` per axis and
    autocorrelation exp(-lag / corr_time_s), as slowly drifting monocular reconstructions produce."""
    a = np.exp(-1.0 / (fps * corr_time_s))
    out = np.empty((num_frames, 3))
    out[0] = rng.normal(scale=sigma_m, size=3)
    innovations = rng.normal(scale=sigma_m * np.sqrt(1 - a * a), size=(num_frames, 3))
    for t in range(1, num_frames):
        out[t] = a * out[t - 1] + innovations[t]
    return out


def noisy_reference(
    motion: RobotMotion,
    sigma_m: float,
    kind: Literal["iid", "drift"] = "iid",
    corr_time_s: float = 1.0,
    seed: int = 0,
) -> RobotMotion:
    rng = np.random.default_rng(seed)
    if sigma_m == 0:
        return motion
    if kind == "iid":
        off = iid_offsets(motion.num_frames, sigma_m, rng)
    elif kind == "drift":
        off = drift_offsets(motion.num_frames, sigma_m, corr_time_s, motion.fps, rng)
    else:
        raise ValueError(f"unknown noise kind {kind!r}")
    pos = motion.body_pos_w + off[:, None, :]
    return replace(motion, body_pos_w=pos, body_lin_vel_w=np.gradient(pos, 1.0 / motion.fps, axis=0))
