"""Reference root-position noise: i.i.d. per frame (the paper) or temporally correlated drift.

The offset moves the whole reference body set, as an error in a reconstruction's global root would.
By default only the positions move (``velocities="clean"``), so that σ means a position error at any
frame rate. ``velocities="recompute"`` takes the body linear velocities from the noisy positions by
central differences instead, as a pipeline that differentiates a jittery reconstruction would: i.i.d.
offsets of std σ then give velocity noise of std σ / (√2 dt) per axis, 0.88 m/s for σ = 2.5 cm at
50 fps (docs/ablations.md#what-an-arm-trains).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Literal

import numpy as np

from egohtr_rl.motion.types import RobotMotion

VELOCITY_MODELS = ("clean", "recompute")  # what ``noisy_reference`` does to the body linear velocities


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
    velocities: Literal["clean", "recompute"] = "clean",
) -> RobotMotion:
    """``motion`` with every body moved by the same per-frame offset (std ``sigma_m`` per axis, metres,
    world frame); ``velocities``: keep the clean body linear velocities or recompute them (module doc)."""
    if velocities not in VELOCITY_MODELS:
        raise ValueError(f"unknown velocity model {velocities!r}: expected one of {', '.join(VELOCITY_MODELS)}")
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
    if velocities == "clean":
        return replace(motion, body_pos_w=pos)
    return replace(motion, body_pos_w=pos, body_lin_vel_w=np.gradient(pos, 1.0 / motion.fps, axis=0))
