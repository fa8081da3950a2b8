"""Resampling in time: linear interpolation for positions and angles, slerp for quaternions."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from egohtr_rl.motion.rotations import quat_slerp
from egohtr_rl.motion.types import HumanMotion


def sample_times(num_frames: int, fps_in: float, fps_out: float) -> np.ndarray:
    """Output sample times (s) covering the input duration, starting at 0."""
    duration = (num_frames - 1) / fps_in
    n_out = int(np.floor(duration * fps_out + 1e-9)) + 1
    return np.arange(n_out) / fps_out


def _bracket(num_frames: int, fps_in: float, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.clip(times_s * fps_in, 0, num_frames - 1)
    i0 = np.minimum(np.floor(x).astype(int), num_frames - 2)
    return i0, x - i0


def lerp_frames(values: np.ndarray, fps_in: float, times_s: np.ndarray) -> np.ndarray:
    i0, a = _bracket(values.shape[0], fps_in, times_s)
    a = a.reshape((-1,) + (1,) * (values.ndim - 1))
    return (1 - a) * values[i0] + a * values[i0 + 1]


def slerp_frames(quat: np.ndarray, fps_in: float, times_s: np.ndarray) -> np.ndarray:
    i0, a = _bracket(quat.shape[0], fps_in, times_s)
    a = np.broadcast_to(a.reshape((-1,) + (1,) * (quat.ndim - 2)), quat[i0].shape[:-1])
    return quat_slerp(quat[i0], quat[i0 + 1], a)


def resample_human(motion: HumanMotion, fps_out: float) -> HumanMotion:
    if fps_out == motion.fps:
        return motion
    times = sample_times(motion.num_frames, motion.fps, fps_out)
    quat = None if motion.quat_w is None else slerp_frames(motion.quat_w, motion.fps, times)
    return replace(motion, fps=float(fps_out), pos_w=lerp_frames(motion.pos_w, motion.fps, times), quat_w=quat)


def resample_qpos(qpos: np.ndarray, quat_cols: slice, fps_in: float, fps_out: float) -> np.ndarray:
    """(T', nq) qpos at ``fps_out``: slerp for the root quaternion columns (wxyz), linear for the rest."""
    if fps_out == fps_in:
        return qpos
    times = sample_times(qpos.shape[0], fps_in, fps_out)
    out = lerp_frames(qpos, fps_in, times)
    out[:, quat_cols] = slerp_frames(qpos[:, quat_cols], fps_in, times)
    return out
