"""Add terrain to a G1 MjSpec as static world geoms with explicit contact pairs (CPU MuJoCo and MJX)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh

from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import posed_frames

FLOOR_GEOM = "floor"


@dataclass(frozen=True)
class ContactOptions:
    robot_geoms: tuple[str, ...] = g1.TERRAIN_CONTACT_GEOMS
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    condim: int = 3
    solref: tuple[float, float] = (0.008, 1.0)


@dataclass(frozen=True)
class BoxGeom:
    """A convex piece that is a box: centre (world), orientation wxyz, half sizes (m)."""

    center_w: tuple[float, float, float]
    quat_w: tuple[float, float, float, float]
    half_size_m: tuple[float, float, float]


def add_terrain(
    spec: mujoco.MjSpec,
    hulls: list[trimesh.Trimesh],
    floor_z_m: float | None = 0.0,
    contact: ContactOptions = ContactOptions(),
    prefix: str = "terrain",
    boxes: tuple[BoxGeom, ...] | list[BoxGeom] = (),
) -> list[str]:
    """Adds a floor plane (unless ``floor_z_m`` is None), one box geom per box and one mesh geom per
    hull, with explicit contact pairs to ``contact.robot_geoms``; returns the terrain geom names."""
    names = []
    if floor_z_m is not None:
        spec.worldbody.add_geom(
            name=FLOOR_GEOM,
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[0, 0, 0.05],
            pos=[0, 0, floor_z_m],
            contype=0,
            conaffinity=0,
            rgba=[0.35, 0.4, 0.45, 1],
        )
        names.append(FLOOR_GEOM)
    for i, box in enumerate(boxes):
        name = f"{prefix}_box_{i:03d}"
        spec.worldbody.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=list(box.center_w),
            quat=list(box.quat_w),
            size=list(box.half_size_m),
            contype=0,
            conaffinity=0,
            rgba=[0.6, 0.5, 0.4, 1],
        )
        names.append(name)
    for i, hull in enumerate(hulls):
        mesh_name = f"{prefix}_hull_{i:03d}"
        spec.add_mesh(name=mesh_name, uservert=np.asarray(hull.vertices, np.float64).ravel().tolist())
        spec.worldbody.add_geom(
            name=mesh_name,
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh_name,
            contype=0,
            conaffinity=0,
            rgba=[0.6, 0.5, 0.4, 1],
        )
        names.append(mesh_name)
    for terrain_geom in names:
        for robot_geom in contact.robot_geoms:
            spec.add_pair(
                name=f"{robot_geom}__{terrain_geom}",
                geomname1=robot_geom,
                geomname2=terrain_geom,
                condim=contact.condim,
                friction=_pair_friction(contact.friction),
                solref=list(contact.solref),
            )
    return names


def _pair_friction(friction: tuple[float, float, float]) -> list[float]:
    """(sliding, torsional, rolling) -> a pair's 5 values (tangent1, tangent2, spin, roll1, roll2)."""
    slide, spin, roll = friction
    return [slide, slide, spin, roll, roll]


def min_terrain_distance_m(
    model: mujoco.MjModel, qpos: np.ndarray, robot_geoms, terrain_geoms, query_m: float = 0.05
) -> np.ndarray:
    """(T,) smallest signed distance between any robot and terrain geom at each qpos frame (m);
    negative = interpenetration; capped at ``query_m``."""
    rg = [model.geom(n).id for n in robot_geoms]
    tg = [model.geom(n).id for n in terrain_geoms]
    fromto = np.zeros(6)
    out = np.full(qpos.shape[0], query_m)
    for t, data in enumerate(posed_frames(model, qpos)):
        out[t] = min(
            (mujoco.mj_geomDistance(model, data, a, b, query_m, fromto) for a in rg for b in tg), default=query_m
        )
    return out


def pair_distances_m(model: mujoco.MjModel, qpos: np.ndarray, query_m: float) -> np.ndarray:
    """(T, npair) distance (m) between each contact pair's two geoms at each qpos frame, capped at
    ``query_m``; negative = interpenetration."""
    fromto = np.zeros(6)
    out = np.full((qpos.shape[0], model.npair), query_m)
    for t, data in enumerate(posed_frames(model, qpos)):
        for i, (a, b) in enumerate(zip(model.pair_geom1, model.pair_geom2)):
            out[t, i] = mujoco.mj_geomDistance(model, data, a, b, query_m, fromto)
    return out


def pair_min_distance_m(model: mujoco.MjModel, qpos: np.ndarray, query_m: float) -> np.ndarray:
    """(npair,) smallest distance (m) between each contact pair's two geoms over the qpos frames,
    capped at ``query_m``."""
    return pair_distances_m(model, qpos, query_m).min(axis=0, initial=query_m)
