"""The G1 (29 DoF) as this project uses it: names, joint orders, PD gains and the MjSpec variants.

PD gains follow BeyondMimic / mjlab: Kp = armature * w^2, Kd = 2 * zeta * armature * w with
w = 2*pi*10 Hz and zeta = 2; action scale = 0.25 * effort_limit / Kp. The armatures come from the
Menagerie model itself (ankles and waist roll/pitch already carry twice the 5020 armature there).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from egohtr_rl.robot.menagerie import g1_mjx_xml

NATURAL_FREQ_HZ = 10.0
DAMPING_RATIO = 2.0
ACTION_SCALE_FRACTION = 0.25
PHYSICS_DT_S = 0.005  # 200 Hz
DECIMATION = 4  # 50 Hz control
CONTROL_DT_S = PHYSICS_DT_S * DECIMATION

ROOT_JOINT = "floating_base_joint"
ROOT_BODY = "pelvis"
ANCHOR_BODY = "torso_link"
FOOT_BODIES = ("left_ankle_roll_link", "right_ankle_roll_link")
HAND_BODIES = ("left_wrist_yaw_link", "right_wrist_yaw_link")
FOOT_SITES = ("left_foot", "right_foot")
HAND_SITES = ("left_palm", "right_palm")
END_EFFECTOR_BODIES = (*FOOT_BODIES, *HAND_BODIES)
# BeyondMimic / mjlab G1 tracking bodies; the root body first
TRACKED_BODIES = (
    "pelvis",
    "left_hip_roll_link",
    "left_knee_link",
    "left_ankle_roll_link",
    "right_hip_roll_link",
    "right_knee_link",
    "right_ankle_roll_link",
    "torso_link",
    "left_shoulder_roll_link",
    "left_elbow_link",
    "left_wrist_yaw_link",
    "right_shoulder_roll_link",
    "right_elbow_link",
    "right_wrist_yaw_link",
)
# collision geoms (g1_mjx.xml names): each foot's, the hands', and those that may touch the terrain
FOOT_GEOMS = (
    ("left_foot1_collision", "left_foot2_collision", "left_foot3_collision"),
    ("right_foot1_collision", "right_foot2_collision", "right_foot3_collision"),
)
HAND_GEOMS = ("left_hand_collision", "right_hand_collision")
SUPPORT_GEOMS = (*FOOT_GEOMS[0], *FOOT_GEOMS[1], *HAND_GEOMS)  # terrain contact with these is never penalised
# the retargeter's clearance geoms
TERRAIN_CONTACT_GEOMS = (
    *SUPPORT_GEOMS,
    "left_shin_collision",
    "right_shin_collision",
    "left_linkage_brace_collision",
    "right_linkage_brace_collision",
    "pelvis_collision",
    "torso_collision",
)
TRAIN_CONTACT_GEOMS = (
    *SUPPORT_GEOMS,
    "left_shin_collision",
    "right_shin_collision",
    "pelvis_collision",
    "torso_collision",
)

# Unitree SDK motor order (unitree_sdk2 G1 29-DoF "JointIndex"), by name.
SDK_JOINT_ORDER = (
    "left_hip_pitch_joint",
    "left_hip_roll_joint",
    "left_hip_yaw_joint",
    "left_knee_joint",
    "left_ankle_pitch_joint",
    "left_ankle_roll_joint",
    "right_hip_pitch_joint",
    "right_hip_roll_joint",
    "right_hip_yaw_joint",
    "right_knee_joint",
    "right_ankle_pitch_joint",
    "right_ankle_roll_joint",
    "waist_yaw_joint",
    "waist_roll_joint",
    "waist_pitch_joint",
    "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint",
    "left_shoulder_yaw_joint",
    "left_elbow_joint",
    "left_wrist_roll_joint",
    "left_wrist_pitch_joint",
    "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint",
    "right_shoulder_yaw_joint",
    "right_elbow_joint",
    "right_wrist_roll_joint",
    "right_wrist_pitch_joint",
    "right_wrist_yaw_joint",
)

# Default standing pose (BeyondMimic G1 init state), by joint-name pattern; unnamed joints are 0.
DEFAULT_POSE_RAD = {
    "hip_pitch": -0.312,
    "knee": 0.669,
    "ankle_pitch": -0.363,
    "elbow": 0.6,
    "left_shoulder_roll": 0.2,
    "right_shoulder_roll": -0.2,
    "shoulder_pitch": 0.2,
}
DEFAULT_ROOT_HEIGHT_M = 0.76

# Height of the G1 standing upright (sole to head top), metres; used to scale humans.
G1_HEIGHT_M = 1.32


@dataclass(frozen=True)
class G1Gains:
    """Per-actuated-joint PD gains and action scale, in MuJoCo joint order."""

    joint_names: tuple[str, ...]
    armature: np.ndarray
    effort_limit_nm: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    action_scale: np.ndarray


def base_spec(visual: bool = True) -> mujoco.MjSpec:
    """Menagerie's g1_mjx.xml (primitive colliders, contacts off) as a fresh spec.

    ``visual=False`` drops the visual meshes (kinematics and collisions are unchanged), which
    cuts compile time from ~1 s to a few ms.
    """
    spec = mujoco.MjSpec.from_file(str(g1_mjx_xml()))
    if not visual:
        for geom in [g for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH]:
            spec.delete(geom)
        for mesh in list(spec.meshes):
            spec.delete(mesh)
    return spec


@functools.cache
def kinematic_model() -> mujoco.MjModel:
    """The plain Menagerie G1 without visual meshes (no terrain); for names, FK and joint limits."""
    return base_spec(visual=False).compile()


def actuated_joint_names(model: mujoco.MjModel | None = None) -> tuple[str, ...]:
    """Hinge joints in MuJoCo (depth-first) order."""
    model = model or kinematic_model()
    return tuple(model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE)


def body_names(model: mujoco.MjModel | None = None) -> tuple[str, ...]:
    """Robot bodies in MuJoCo order, without the world body."""
    model = model or kinematic_model()
    root = model.body(ROOT_BODY).id
    return tuple(model.body(b).name for b in range(1, model.nbody) if _is_descendant(model, b, root))


def _is_descendant(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body != 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return False


def default_joint_pos(joint_names: tuple[str, ...] | None = None) -> np.ndarray:
    names = joint_names or actuated_joint_names()
    out = np.zeros(len(names))
    for i, name in enumerate(names):
        for key, value in DEFAULT_POSE_RAD.items():
            if key in name:
                out[i] = value
    return out


def default_qpos(model: mujoco.MjModel | None = None) -> np.ndarray:
    """Free-joint root at DEFAULT_ROOT_HEIGHT_M, identity orientation, default joint angles."""
    model = model or kinematic_model()
    qpos = model.qpos0.copy()
    root = model.joint(ROOT_JOINT)
    qpos[root.qposadr[0] : root.qposadr[0] + 7] = [0, 0, DEFAULT_ROOT_HEIGHT_M, 1, 0, 0, 0]
    for name, value in zip(actuated_joint_names(model), default_joint_pos(actuated_joint_names(model))):
        qpos[model.joint(name).qposadr[0]] = value
    return qpos


def joint_qpos_indices(model: mujoco.MjModel, joint_names: tuple[str, ...]) -> np.ndarray:
    return np.array([model.joint(n).qposadr[0] for n in joint_names])


def joint_dof_indices(model: mujoco.MjModel, joint_names: tuple[str, ...]) -> np.ndarray:
    return np.array([model.joint(n).dofadr[0] for n in joint_names])


SOFT_LIMIT_FRACTION = 0.9  # the env's soft joint limits: this share of each range, about its middle


def soft_joint_limits(model: mujoco.MjModel, joint_names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) rad: ``SOFT_LIMIT_FRACTION`` of each joint's range about its middle."""
    jr = np.array([model.jnt_range[model.joint(n).id] for n in joint_names])
    mid, half = jr.mean(1), (jr[:, 1] - jr[:, 0]) / 2
    return mid - SOFT_LIMIT_FRACTION * half, mid + SOFT_LIMIT_FRACTION * half


def reorder(values: np.ndarray, from_names: tuple[str, ...], to_names: tuple[str, ...]) -> np.ndarray:
    """Reorder the last axis of ``values`` from one joint-name order to another, by name."""
    index = {n: i for i, n in enumerate(from_names)}
    missing = [n for n in to_names if n not in index]
    if missing:
        raise KeyError(f"joints not in the source order: {missing}")
    return np.asarray(values)[..., [index[n] for n in to_names]]


def gains(model: mujoco.MjModel | None = None) -> G1Gains:
    model = model or kinematic_model()
    names = actuated_joint_names(model)
    armature = np.array([model.dof_armature[model.joint(n).dofadr[0]] for n in names])
    effort = np.array([model.jnt_actfrcrange[model.joint(n).id][1] for n in names])
    omega = 2 * np.pi * NATURAL_FREQ_HZ
    kp = armature * omega**2
    kd = 2 * DAMPING_RATIO * armature * omega
    return G1Gains(names, armature, effort, kp, kd, ACTION_SCALE_FRACTION * effort / kp)


def training_spec() -> mujoco.MjSpec:
    """The project's training variant of the G1, before terrain is added.

    Primitive colliders from g1_mjx.xml, position actuators with armature-derived Kp/Kd,
    200 Hz physics, toe/heel sites on both feet and a ``default`` keyframe.
    """
    spec = base_spec()
    spec.option.timestep = PHYSICS_DT_S
    model = spec.compile()
    g = gains(model)
    for act in spec.actuators:
        i = g.joint_names.index(act.target)
        act.gainprm[0] = g.stiffness[i]
        act.biasprm[0:3] = [0.0, -g.stiffness[i], -g.damping[i]]
        act.forcelimited = 1
        act.forcerange = [-g.effort_limit_nm[i], g.effort_limit_nm[i]]
    for side, foot in zip(("left", "right"), FOOT_BODIES):
        body = spec.body(foot)
        # Sole extremes of the foot box (g1_mjx foot_box: centre 0.04 0 -0.029, half size 0.09 0.03 0.008).
        body.add_site(name=f"{side}_toe", pos=[0.13, 0.0, -0.037], size=[0.01, 0, 0])
        body.add_site(name=f"{side}_heel", pos=[-0.05, 0.0, -0.037], size=[0.01, 0, 0])
    qpos = default_qpos(model)
    spec.add_key(name="default", qpos=qpos, ctrl=default_joint_pos(g.joint_names))
    return spec
