"""Human -> robot scaling and the shared motion/terrain transform."""

from __future__ import annotations

import numpy as np

from egohtr_rl.motion.skeleton_map import SkeletonMap, bone_height
from egohtr_rl.motion.types import HumanMotion


def heading_rad(motion: HumanMotion, smap: SkeletonMap, frame: int = 0) -> float:
    """Facing direction (yaw of the pelvis x axis: hips' left vector rotated by -90 deg) at ``frame``."""
    left = motion.joint(smap.landmarks["left_hip"])[frame] - motion.joint(smap.landmarks["right_hip"])[frame]
    return float(np.arctan2(left[1], left[0]) - np.pi / 2)


def world_transform(scale: float, yaw_rad: float) -> np.ndarray:
    """4x4: uniform scaling about the origin, then a yaw rotation about z."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    t = np.eye(4)
    t[:3, :3] = scale * np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return t


def apply_transform(points: np.ndarray, transform: np.ndarray) -> np.ndarray:
    return points @ transform[:3, :3].T + transform[:3, 3]


def estimate_height_m(motion: HumanMotion, smap: SkeletonMap, ankle_height_m: float) -> float:
    """Standing height (m): ankle height above the sole plus the bone chain up to the head top."""
    return ankle_height_m + bone_height(motion, smap) + smap.head_top_offset_m
