"""Retargeting quality figures (millimetres unless named otherwise)."""

from __future__ import annotations

import mujoco
import numpy as np

from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot import g1
from egohtr_rl.scene.mjcf import min_terrain_distance_m

JOINT_LIMIT_TOLERANCE_RAD = 1e-4
PENETRATION_QUERY_DISTANCE_M = 0.05


def penetration_m(
    model: mujoco.MjModel, qpos: np.ndarray, robot_geoms: tuple[str, ...], terrain_geoms: list[str]
) -> np.ndarray:
    """(T,) deepest robot-terrain penetration at each frame (m, >= 0; 0 where nothing interpenetrates)."""
    dist = min_terrain_distance_m(model, qpos, robot_geoms, terrain_geoms, PENETRATION_QUERY_DISTANCE_M)
    return np.maximum(-dist, 0.0)


def joint_limit_violations(motion: RobotMotion, model: mujoco.MjModel) -> int:
    count = 0
    for i, name in enumerate(motion.joint_names):
        lo, hi = model.jnt_range[model.joint(name).id]
        q = motion.joint_pos[:, i]
        count += int(np.sum((q < lo - JOINT_LIMIT_TOLERANCE_RAD) | (q > hi + JOINT_LIMIT_TOLERANCE_RAD)))
    return count


def _stats_mm(values_m: np.ndarray) -> dict:
    if values_m.size == 0:
        return {"mean": None, "median": None, "max": None}
    return {
        "mean": round(float(np.mean(values_m)) * 1e3, 2),
        "median": round(float(np.median(values_m)) * 1e3, 2),
        "max": round(float(np.max(values_m)) * 1e3, 2),
    }


def quality_report(
    motion: RobotMotion,
    model: mujoco.MjModel,
    qpos: np.ndarray,
    target_bodies: tuple[str, ...],
    human_target_pos_w: np.ndarray,
    contact: np.ndarray,
    robot_geoms: tuple[str, ...],
    terrain_geoms: list[str],
) -> dict:
    """human_target_pos_w: (T, N, 3) scaled-human targets before foot locking, for ``target_bodies``."""
    body_idx = [motion.body_index(b) for b in target_bodies]
    body_err = np.linalg.norm(motion.body_pos_w[:, body_idx] - human_target_pos_w, axis=-1)
    per_body = {b: round(float(body_err[:, i].mean()) * 1e3, 1) for i, b in enumerate(target_bodies)}
    foothold, skate = [], []
    for side, (foot, site) in enumerate(zip(g1.FOOT_BODIES, g1.FOOT_SITES)):
        if foot not in target_bodies:
            continue
        c = contact[:, side]
        robot_foot = motion.body_pos_w[:, motion.body_index(foot)]
        human_foot = human_target_pos_w[:, target_bodies.index(foot)]
        foothold.append(np.linalg.norm(robot_foot[c, :2] - human_foot[c, :2], axis=1))
        both = c[1:] & c[:-1]
        step = np.linalg.norm(np.diff(robot_foot[:, :2], axis=0), axis=1)
        skate.append(step[both])
    pen_m = penetration_m(model, qpos, robot_geoms, terrain_geoms) if terrain_geoms else np.zeros(len(qpos))
    skate_all = np.concatenate(skate) if skate else np.zeros(0)
    return {
        "body_error_mm": {**_stats_mm(body_err.ravel()), "per_body_mean": per_body},
        "foothold_error_mm": _stats_mm(np.concatenate(foothold) if foothold else np.zeros(0)),
        "foot_skating_mm_per_frame": {
            **_stats_mm(skate_all),
            "p95": None if skate_all.size == 0 else round(float(np.percentile(skate_all, 95)) * 1e3, 2),
        },
        "max_penetration_mm": round(float(pen_m.max()) * 1e3, 2),
        "max_penetration_frame": int(np.argmax(pen_m)),
        # per frame, for the viewer's plot (0.1 mm steps keep a 1250-frame clip's list short)
        "penetration_mm_per_frame": [round(float(x) * 1e3, 1) for x in pen_m],
        "joint_limit_violations": joint_limit_violations(motion, g1.kinematic_model()),
        "contact_fraction": [round(float(x), 3) for x in contact.mean(axis=0)],
    }
