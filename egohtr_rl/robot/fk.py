"""G1 forward kinematics over a whole trajectory: qpos sequence -> RobotMotion."""

from __future__ import annotations

import mujoco
import numpy as np

from egohtr_rl.motion.rotations import angular_velocity_w
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot import g1


def posed_frames(model: mujoco.MjModel, qpos: np.ndarray):
    """Yields one MjData posed (kinematics only) at each qpos frame in turn; it is reused, so read
    what you need before the next frame."""
    data = mujoco.MjData(model)
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        yield data


def qpos_from_motion(motion: RobotMotion, model: mujoco.MjModel | None = None) -> np.ndarray:
    """(T, nq) qpos of the kinematic model: root pose from the pelvis body, joints by name."""
    model = model or g1.kinematic_model()
    qpos = np.tile(model.qpos0, (motion.num_frames, 1))
    adr = model.joint(g1.ROOT_JOINT).qposadr[0]
    qpos[:, adr : adr + 3] = motion.root_pos_w
    qpos[:, adr + 3 : adr + 7] = motion.root_quat_w
    for i, name in enumerate(motion.joint_names):
        qpos[:, model.joint(name).qposadr[0]] = motion.joint_pos[:, i]
    return qpos


def qpos_from_root_joints(
    root_pos_w: np.ndarray,
    root_quat_wxyz: np.ndarray,
    joint_pos_rad: np.ndarray,
    joint_names: tuple[str, ...],
    model: mujoco.MjModel | None = None,
) -> np.ndarray:
    """(T, nq) qpos from a root pose (m, wxyz, normalised here) and joint angles looked up by name."""
    model = model or g1.kinematic_model()
    qpos = np.tile(model.qpos0, (len(root_pos_w), 1))
    adr = model.joint(g1.ROOT_JOINT).qposadr[0]
    qpos[:, adr : adr + 3] = root_pos_w
    qpos[:, adr + 3 : adr + 7] = root_quat_wxyz / np.linalg.norm(root_quat_wxyz, axis=1, keepdims=True)
    for i, name in enumerate(joint_names):
        qpos[:, model.joint(name).qposadr[0]] = joint_pos_rad[:, i]
    return qpos


def motion_from_qpos(
    qpos: np.ndarray,
    fps: float,
    contact: np.ndarray | None = None,
    terrain_transform_w: np.ndarray | None = None,
    model: mujoco.MjModel | None = None,
    source: str = "<memory>",
) -> RobotMotion:
    """Run FK per frame; velocities by central differences (joint) and quaternion rates (bodies)."""
    model = model or g1.kinematic_model()
    joint_names = g1.actuated_joint_names(model)
    bodies = g1.body_names(model)
    body_ids = np.array([model.body(b).id for b in bodies])
    t = qpos.shape[0]
    pos = np.zeros((t, len(bodies), 3))
    quat = np.zeros((t, len(bodies), 4))
    for i, data in enumerate(posed_frames(model, qpos)):
        pos[i] = data.xpos[body_ids]
        quat[i] = data.xquat[body_ids]
    joint_pos = qpos[:, g1.joint_qpos_indices(model, joint_names)]
    dt = 1.0 / fps
    return RobotMotion(
        fps=fps,
        joint_names=joint_names,
        body_names=bodies,
        joint_pos=joint_pos,
        joint_vel=np.gradient(joint_pos, dt, axis=0),
        body_pos_w=pos,
        body_quat_w=quat,
        body_lin_vel_w=np.gradient(pos, dt, axis=0),
        body_ang_vel_w=angular_velocity_w(quat, fps),
        contact=np.zeros((t, 2), bool) if contact is None else contact,
        terrain_transform_w=np.eye(4) if terrain_transform_w is None else terrain_transform_w,
        source=source,
    )
