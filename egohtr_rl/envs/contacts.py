"""Which robot bodies the reference itself brings onto the terrain, frame by frame.

The undesired-contact penalty exempts a body at a frame where the reference pose puts one of its
collision geoms within a margin of a terrain geom (a kneeling climb rests the shins on the box), and
counts touching bodies, not contact points.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot.fk import qpos_from_motion
from egohtr_rl.scene.mjcf import pair_distances_m


@dataclass(frozen=True)
class PenalisedContacts:
    """Robot bodies whose terrain contacts are penalised, and when the reference touches with them."""

    body_names: tuple[str, ...]  # (K,)
    geom_body: np.ndarray  # (ngeom,) int: index into body_names of each geom's body, -1 if not penalised
    reference_touch: np.ndarray  # (T, K) bool: the reference pose touches the terrain with that body


def robot_pair_geoms(model: mujoco.MjModel) -> list[int]:
    """Geom ids on the robot side of the explicit contact pairs (the side not fixed to the world)."""
    out = []
    for a, b in zip(model.pair_geom1, model.pair_geom2):
        out.append(int(a) if model.geom_bodyid[a] != 0 else int(b))
    return out


def penalised_contacts(
    model: mujoco.MjModel, motion: RobotMotion, allowed_geoms: tuple[str, ...], margin_m: float
) -> PenalisedContacts:
    """Bodies of the robot's terrain-pair geoms other than ``allowed_geoms`` (feet, hands), and per
    reference frame whether such a body is within ``margin_m`` of the terrain in the reference pose."""
    allowed = {model.geom(n).id for n in allowed_geoms}
    robot_geoms = robot_pair_geoms(model)
    bodies = sorted({int(model.geom_bodyid[g]) for g in robot_geoms if g not in allowed})
    names = tuple(model.body(b).name for b in bodies)
    geom_body = np.full(model.ngeom, -1, np.int32)
    for g in set(robot_geoms) - allowed:
        geom_body[g] = bodies.index(int(model.geom_bodyid[g]))
    touch = np.zeros((motion.num_frames, len(bodies)), bool)
    if model.npair and bodies:
        dist_m = pair_distances_m(model, qpos_from_motion(motion, model), query_m=2 * margin_m + 0.01)
        for i, g in enumerate(robot_geoms):
            if geom_body[g] >= 0:
                touch[:, geom_body[g]] |= dist_m[:, i] <= margin_m
    return PenalisedContacts(names, geom_body, touch)
