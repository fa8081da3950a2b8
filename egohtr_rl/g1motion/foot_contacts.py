"""Foot-contact labels derived from a G1 motion's own feet (for motions that carry none).

Same rule and thresholds as the retargeter (``motion.contact_labels``): a foot is in contact while its
ankle is within ``max_height_m`` of its flat-foot height above the terrain and moves slowly.
"""

from __future__ import annotations

import mujoco
import numpy as np
import trimesh

from egohtr_rl.motion.contact_labels import ContactOptions, foot_contact_labels
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot import g1
from egohtr_rl.scene.heights import top_heights


def ankle_rest_heights_m(model: mujoco.MjModel | None = None) -> np.ndarray:
    """(2,) height of each ankle body above its sole site in the default standing pose (left, right)."""
    model = model or g1.kinematic_model()
    data = mujoco.MjData(model)
    data.qpos[:] = g1.default_qpos(model)
    mujoco.mj_kinematics(model, data)
    return np.array([data.body(b).xpos[2] - data.site(s).xpos[2] for b, s in zip(g1.FOOT_BODIES, g1.FOOT_SITES)])


def derive_foot_contacts(
    motion: RobotMotion, terrain_w: trimesh.Trimesh | None = None, options: ContactOptions = ContactOptions()
) -> np.ndarray:
    """(T, 2) bool (left, right) from ankle height above the terrain (floor z = 0 without one) and speed.

    terrain_w: the terrain mesh already in the motion's world frame (its terrain_transform_w applied).
    """
    rest_m = ankle_rest_heights_m()
    labels = []
    for side, body in enumerate(g1.FOOT_BODIES):
        ankle_w = motion.body_pos_w[:, motion.body_index(body)]
        ground_z_m = np.zeros(len(ankle_w)) if terrain_w is None else top_heights(terrain_w, ankle_w[:, :2])
        labels.append(foot_contact_labels(ankle_w, ground_z_m, rest_m[side], motion.fps, options))
    return np.stack(labels, axis=1)
