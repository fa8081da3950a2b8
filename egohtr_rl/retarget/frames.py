"""Body orientation frames built from joint positions (x forward, y left, z up, like the G1's bodies).

Building every target orientation from positions treats all input formats alike (joint-position
files carry no rotations) and needs no per-skeleton rest-pose offsets.
"""

from __future__ import annotations

import numpy as np

from egohtr_rl.motion.skeleton_map import SkeletonMap, mean_joint

UP_W = np.array([0.0, 0.0, 1.0])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def frame_from_lateral_up(left_w: np.ndarray, up_hint_w: np.ndarray) -> np.ndarray:
    """Rotation matrices (T, 3, 3) with y along ``left_w`` and z the up hint made orthogonal to it."""
    y = _unit(left_w)
    z = _unit(up_hint_w - np.sum(up_hint_w * y, axis=-1, keepdims=True) * y)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def frame_from_forward(forward_w: np.ndarray, pitch_offset_rad: float = 0.0) -> np.ndarray:
    """Foot frames: x along ``forward_w`` pitched up by ``pitch_offset_rad``, y horizontal, z up-ish."""
    x = _unit(forward_w)
    y = _unit(np.cross(UP_W, x))
    z = np.cross(x, y)
    c, s = np.cos(pitch_offset_rad), np.sin(pitch_offset_rad)
    # rotate (x, z) about y by -pitch_offset: a toe-down rest vector becomes horizontal
    x_new = c * x + s * z
    z_new = -s * x + c * z
    return np.stack([x_new, y, z_new], axis=-1)


def foot_pitch_rad(ankle_w: np.ndarray, toe_w: np.ndarray, contact: np.ndarray) -> float:
    """Median downward pitch of the ankle->toe vector over contact frames (the flat-foot rest pitch)."""
    v = toe_w - ankle_w
    pitch = np.arctan2(-v[:, 2], np.linalg.norm(v[:, :2], axis=1))
    sel = pitch[contact] if contact.any() else pitch
    return float(np.median(sel))


def build_frames(
    smap: SkeletonMap, joint_names: tuple[str, ...], pos_w: np.ndarray, foot_contact: np.ndarray
) -> dict[str, np.ndarray]:
    """Every frame kind a map may ask for, (T, 3, 3) each."""
    lm = smap.landmarks

    def j(key: str) -> np.ndarray:
        return mean_joint(pos_w, joint_names, (lm[key],))

    frames = {
        "pelvis": frame_from_lateral_up(
            j("left_hip") - j("right_hip"), j("spine") - 0.5 * (j("left_hip") + j("right_hip"))
        ),
        "torso": frame_from_lateral_up(j("left_shoulder") - j("right_shoulder"), j("neck") - j("spine")),
    }
    for i, side in enumerate(("left", "right")):
        ankle, toe = j(f"{side}_ankle"), j(f"{side}_toe")
        frames[f"{side}_foot"] = frame_from_forward(toe - ankle, foot_pitch_rad(ankle, toe, foot_contact[:, i]))
    return frames
