"""The retargeting stage: HumanMotion (+ terrain mesh) -> RobotMotion and a quality report."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np
import trimesh
from scipy.ndimage import median_filter

from egohtr_rl.motion import contact_labels as contact_mod
from egohtr_rl.motion.resample import resample_human
from egohtr_rl.motion.skeleton_map import SkeletonMap, check_joints, mean_joint, validate_robot_bodies
from egohtr_rl.motion.types import HumanMotion, RobotMotion
from egohtr_rl.retarget.frames import build_frames, frame_from_forward
from egohtr_rl.retarget.ik import BodyTargets, IkOptions, Solver, ik_model
from egohtr_rl.retarget.report import quality_report
from egohtr_rl.retarget.scaling import apply_transform, estimate_height_m, heading_rad, world_transform
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import motion_from_qpos
from egohtr_rl.scene.convex import ConvexOptions, convex_pieces
from egohtr_rl.scene.heights import top_heights
from egohtr_rl.scene.mjcf import add_terrain

FEET = (("left", g1.FOOT_BODIES[0], g1.FOOT_SITES[0]), ("right", g1.FOOT_BODIES[1], g1.FOOT_SITES[1]))


@dataclass(frozen=True)
class RetargetOptions:
    fps_out: float = 50.0
    human_height_m: float | None = None  # None: estimated from bone lengths
    terrain_scale: Literal["scaled", "real"] = "scaled"
    heading_deg: float | None = None  # initial facing direction in the output; None keeps the input's
    lock_feet: bool = True  # hold each foot still and flat on the terrain during its contacts
    contact: contact_mod.ContactOptions = field(default_factory=contact_mod.ContactOptions)
    ik: IkOptions = field(default_factory=IkOptions)
    collision_geoms: tuple[str, ...] = g1.TERRAIN_CONTACT_GEOMS
    convex: ConvexOptions = field(default_factory=ConvexOptions)


@dataclass(frozen=True, eq=False)
class ScaledHuman:
    """The human as the IK saw it, in the output world (robot scale, z-up): for judging a retarget
    joint by joint (``egohtr-rl view HUMAN --skeleton``)."""

    joint_names: tuple[str, ...]
    pos_w: np.ndarray  # (T, J, 3) every joint, scaled and turned like the terrain
    target_bodies: tuple[str, ...]  # (N,) the G1 bodies the IK drives
    target_pos_w: np.ndarray  # (T, N, 3) their targets (feet locked on the terrain)
    target_joints: tuple[tuple[str, ...], ...]  # (N,) the human joints each target is the mean of


@dataclass(frozen=True)
class RetargetResult:
    motion: RobotMotion
    report: dict
    human: ScaledHuman | None = None


def _robot_ankle_height_m(model: mujoco.MjModel) -> float:
    """Ankle-roll body origin above the lowest point of the foot's collision geoms, foot flat."""
    data = mujoco.MjData(model)
    data.qpos[:] = g1.default_qpos(model)
    mujoco.mj_kinematics(model, data)
    foot = model.body(FEET[0][1]).id
    lowest = min(
        data.geom_xpos[g][2] - model.geom_size[g][0]  # capsule: centre-line height minus radius
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == foot and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
    )
    return float(data.body(foot).xpos[2] - lowest)


class Ground:
    """Terrain top-surface heights in the output world (floor at z = 0 everywhere else)."""

    def __init__(self, mesh_w: trimesh.Trimesh | None):
        self.mesh_w = mesh_w

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy)
        if self.mesh_w is None:
            return np.zeros(xy.shape[:-1])
        return top_heights(self.mesh_w, xy.reshape(-1, 2)).reshape(xy.shape[:-1])


@dataclass(frozen=True)
class Problem:
    """Everything the IK needs for one clip, in the output world (robot scale, z-up)."""

    human: HumanMotion  # resampled to the output rate, not yet scaled
    targets: BodyTargets  # with feet locked on the terrain
    human_target_pos_w: np.ndarray  # the same targets before foot locking (for the report)
    human_pos_w: np.ndarray  # (T, J, 3) every human joint, scaled, in the output world
    model: mujoco.MjModel  # G1 + terrain geoms
    terrain_geoms: list[str]
    contact: np.ndarray  # (T, 2) bool
    transform: np.ndarray  # 4x4, terrain mesh -> output world
    height_m: float
    scale: float
    num_hulls: int


def prepare(
    human: HumanMotion,
    smap: SkeletonMap,
    terrain_mesh: trimesh.Trimesh | None = None,
    options: RetargetOptions = RetargetOptions(),
) -> Problem:
    """Scale, contacts, orientation frames and body targets; the IK model with the terrain."""
    check_joints(smap, human.joint_names, human.source)
    validate_robot_bodies(smap, g1.body_names())
    lm = smap.landmarks
    h = resample_human(human, options.fps_out)
    names = h.joint_names

    # 1. scale and heading, shared by motion and terrain
    raw_ground = Ground(terrain_mesh)
    ankles_raw = np.stack([h.joint(lm["left_ankle"]), h.joint(lm["right_ankle"])], 1)
    ankle_height_raw = float(np.percentile(ankles_raw[..., 2] - raw_ground(ankles_raw[..., :2]), 5))
    height = options.human_height_m or estimate_height_m(h, smap, ankle_height_raw)
    scale = g1.G1_HEIGHT_M / height
    yaw = 0.0 if options.heading_deg is None else np.deg2rad(options.heading_deg) - heading_rad(h, smap)
    if options.terrain_scale == "scaled":
        transform = world_transform(scale, yaw)
        pos_w = apply_transform(h.pos_w, transform)
    else:  # terrain stays at real scale: scale the body about the ground point under the root
        transform = world_transform(1.0, yaw)
        root = h.joint(lm["root"])
        centre = np.column_stack([root[:, :2], median_filter(raw_ground(root[:, :2]), size=int(options.fps_out) | 1)])
        pos_w = apply_transform(centre[:, None] + scale * (h.pos_w - centre[:, None]), transform)
    mesh_w = None if terrain_mesh is None else terrain_mesh.copy().apply_transform(transform)
    ground = Ground(mesh_w)

    # 2. foot contacts of the scaled human
    ankle_w = np.stack([mean_joint(pos_w, names, (lm[f"{s}_ankle"],)) for s, _, _ in FEET], 1)
    ankle_ground = ground(ankle_w[..., :2])
    ankle_height = float(np.percentile(ankle_w[..., 2] - ankle_ground, 5))
    contact = np.stack(
        [
            contact_mod.foot_contact_labels(ankle_w[:, i], ankle_ground[:, i], ankle_height, h.fps, options.contact)
            for i in range(2)
        ],
        1,
    )

    # 3. body targets
    frames = build_frames(smap, names, pos_w, contact)
    n, nb = h.num_frames, len(smap.bodies)
    tpos = np.zeros((n, nb, 3))
    trot = np.tile(np.eye(3), (n, nb, 1, 1))
    for i, b in enumerate(smap.bodies):
        tpos[:, i] = mean_joint(pos_w, names, b.human)
        if b.frame != "none":
            trot[:, i] = frames[b.frame]
        tpos[:, i] += np.einsum("tij,j->ti", trot[:, i], np.array(b.offset_m))
    spec = g1.base_spec(visual=False)
    hulls = [] if mesh_w is None else convex_pieces(mesh_w, options.convex)
    terrain_geoms = add_terrain(spec, hulls, floor_z_m=0.0)
    model = ik_model(spec, options.collision_geoms, terrain_geoms)
    robot_ankle = _robot_ankle_height_m(model)
    human_tpos = tpos.copy()
    for side_i, (side, body, _) in enumerate(FEET):
        idx = [i for i, b in enumerate(smap.bodies) if b.robot == body]
        if not idx:
            continue
        i = idx[0]
        tpos[:, i, 2] += robot_ankle - ankle_height
        human_tpos[:, i] = tpos[:, i]
        if options.lock_feet:
            _lock_foot(tpos[:, i], trot[:, i], contact[:, side_i], ground, robot_ankle)
    targets = BodyTargets(
        bodies=tuple(b.robot for b in smap.bodies),
        pos_w=tpos,
        rot_w=trot,
        pos_weight=np.array([b.pos_weight for b in smap.bodies]),
        rot_weight=np.array([b.rot_weight for b in smap.bodies]),
    )
    return Problem(h, targets, human_tpos, pos_w, model, terrain_geoms, contact, transform, height, scale, len(hulls))


def retarget(
    human: HumanMotion,
    smap: SkeletonMap,
    terrain_mesh: trimesh.Trimesh | None = None,
    options: RetargetOptions = RetargetOptions(),
    progress: bool = True,
) -> RetargetResult:
    t_start = time.perf_counter()
    pb = prepare(human, smap, terrain_mesh, options)
    h, n = pb.human, pb.human.num_frames
    t_ik = time.perf_counter()
    solver = Solver(pb.model, pb.targets, options.collision_geoms, pb.terrain_geoms, options.ik, h.fps)
    qpos = solver.solve(progress=progress)
    ik_s = time.perf_counter() - t_ik
    kin = g1.kinematic_model()
    qpos_kin = to_kinematic_qpos(qpos, pb.model, kin)
    motion = motion_from_qpos(
        qpos_kin, h.fps, contact=pb.contact, terrain_transform_w=pb.transform, model=kin, source=human.source
    )
    report = quality_report(
        motion,
        pb.model,
        qpos,
        pb.targets.bodies,
        pb.human_target_pos_w,
        pb.contact,
        options.collision_geoms,
        pb.terrain_geoms,
    )
    total_s = time.perf_counter() - t_start
    report.update(
        {
            "source": human.source,
            "skeleton": smap.name,
            "input_frames": human.num_frames,
            "input_fps": human.fps,
            "output_frames": n,
            "output_fps": h.fps,
            "human_height_m": round(pb.height_m, 4),
            "scale": round(pb.scale, 5),
            "terrain_scale": options.terrain_scale,
            "terrain_hulls": pb.num_hulls,
            "ik_seconds": round(ik_s, 3),
            "ik_frames_per_s": round(n / ik_s, 1),
            "stage_seconds": round(total_s, 3),
        }
    )
    human_w = ScaledHuman(
        h.joint_names, pb.human_pos_w, pb.targets.bodies, pb.targets.pos_w, tuple(b.human for b in smap.bodies)
    )
    return RetargetResult(motion, report, human_w)


def _lock_foot(pos: np.ndarray, rot: np.ndarray, contact: np.ndarray, ground: Ground, robot_ankle_m: float) -> None:
    """Within each contact run: mean position, standing on the ground, flat, mean heading. In place."""
    for start, stop in contact_mod.contact_segments(contact):
        xy = pos[start:stop, :2].mean(axis=0)
        z = float(ground(xy[None])[0]) + robot_ankle_m
        fwd = rot[start:stop, :, 0].mean(axis=0)
        fwd[2] = 0.0
        pos[start:stop] = [xy[0], xy[1], z]
        rot[start:stop] = frame_from_forward(fwd[None])[0]


def to_kinematic_qpos(qpos: np.ndarray, model: mujoco.MjModel, kin: mujoco.MjModel) -> np.ndarray:
    """Map qpos of the IK model (robot + terrain) onto the plain robot model by joint name."""
    out = np.tile(kin.qpos0, (qpos.shape[0], 1))
    for j in range(kin.njnt):
        name = kin.joint(j).name
        width = 7 if kin.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE else 1
        src = model.joint(name).qposadr[0]
        dst = kin.jnt_qposadr[j]
        out[:, dst : dst + width] = qpos[:, src : src + width]
    return out
