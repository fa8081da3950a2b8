"""Build a TrackingEnv from a task: reference clip, terrain (cached scene build), G1 model."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from egohtr_rl.envs.config import EnvConfig
from egohtr_rl.envs.physics import add_contact_sensors
from egohtr_rl.envs.tracking import TrackingEnv
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import qpos_from_motion
from egohtr_rl.scene.build import Terrain, build_cached, footprint_from_motion
from egohtr_rl.scene.heightmap import Heightmap
from egohtr_rl.scene.mjcf import FLOOR_GEOM, ContactOptions, add_terrain, min_terrain_distance_m, pair_min_distance_m
from egohtr_rl.tasks import TaskSpec, task_motion

PENETRATION_LIMIT_M = 0.01
FLAT_MARGIN_M = 2.0


@dataclass(frozen=True)
class EnvParts:
    model: mujoco.MjModel
    motion: RobotMotion
    heightmap: Heightmap
    valid_start: np.ndarray
    terrain: Terrain | None
    terrain_key: str | None = None  # the scene cache's key of the terrain build


def flat_heightmap(motion: RobotMotion) -> Heightmap:
    root = motion.root_pos_w
    lo = root[:, :2].min(0) - FLAT_MARGIN_M
    hi = root[:, :2].max(0) + FLAT_MARGIN_M
    n = np.ceil((hi - lo) / 0.1).astype(int) + 1
    return Heightmap(np.zeros((n[1], n[0])), lo, 0.1)


def valid_start_frames(model: mujoco.MjModel, motion: RobotMotion, terrain_geoms: list[str], robot_geoms) -> np.ndarray:
    """Frames whose reference pose does not interpenetrate the terrain by more than 1 cm."""
    ok = (
        min_terrain_distance_m(model, qpos_from_motion(motion, model), robot_geoms, terrain_geoms)
        > -PENETRATION_LIMIT_M
    )
    ok[-1] = False  # an episode must have at least one step
    return ok


def prune_far_pairs(spec: mujoco.MjSpec, model: mujoco.MjModel, qpos: np.ndarray, margin_m: float) -> mujoco.MjModel:
    """Drops robot-terrain pairs whose geoms stay farther apart than ``margin_m`` in every reference
    frame (floor pairs always stay) and recompiles. MJX evaluates every pair in every env at every
    step whatever the distance, so a box the clip never comes near costs as much as the one it stands on."""
    floor_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    dist_m = pair_min_distance_m(model, qpos, query_m=2 * margin_m)
    is_floor = (model.pair_geom1 == floor_id) | (model.pair_geom2 == floor_id)
    far = {model.pair(i).name for i in np.flatnonzero((dist_m > margin_m) & ~is_floor)}
    if not far:
        return model
    for pair in [p for p in spec.pairs if p.name in far]:
        spec.delete(pair)
    return spec.compile()


def build_parts(task: TaskSpec, world_motion: RobotMotion | None = None) -> EnvParts:
    """``world_motion`` (default: the task's ``world_reference``, else its reference) is the clip whose
    footprint crops the terrain and whose poses pick the kept contact pairs; a noisy copy of a
    reference trains in its clean world."""
    motion = task_motion(task)
    if world_motion is None and task.world_reference is not None:
        world_motion = task_motion(task, task.world_reference)
    world = motion if world_motion is None else world_motion
    spec = g1.training_spec()
    contact = ContactOptions(robot_geoms=g1.TRAIN_CONTACT_GEOMS)
    if task.terrain_mesh is not None:
        terrain, _, key_dir = build_cached(task.terrain_mesh, world.terrain_transform_w, footprint_from_motion(world))
        names = add_terrain(spec, terrain.hulls, terrain.floor_z_m, contact, boxes=terrain.boxes)
        heightmap = terrain.heightmap
    else:
        terrain, key_dir = None, None
        names = add_terrain(spec, [], 0.0, contact)
        heightmap = flat_heightmap(world)
    for sensor in list(spec.sensors):  # Menagerie's IMU sensors: nothing reads them, Warp would compute them
        spec.delete(sensor)
    add_contact_sensors(spec, tuple(g for g in g1.TRAIN_CONTACT_GEOMS if g not in g1.SUPPORT_GEOMS))
    model = spec.compile()
    if task.pair_margin_m > 0:
        model = prune_far_pairs(spec, model, qpos_from_motion(world, model), task.pair_margin_m)
    valid = valid_start_frames(model, motion, names, g1.TRAIN_CONTACT_GEOMS)
    return EnvParts(model, motion, heightmap, valid, terrain, None if key_dir is None else key_dir.name)


def make_env(
    task: TaskSpec, config: EnvConfig = EnvConfig(), parts: EnvParts | None = None, num_worlds: int = 1
) -> TrackingEnv:
    """``num_worlds``: the most envs stepped at once (the Warp implementation sizes its buffers for them)."""
    parts = parts or build_parts(task)
    return TrackingEnv(parts.model, parts.motion, parts.heightmap, parts.valid_start, config, num_worlds)
