"""What the viewer draws, as plain meshes: the G1's visual meshes (decimated for a browser) posed per
frame by MuJoCo's kinematics, and the static geoms of a MuJoCo scene (the terrain pieces)."""

from __future__ import annotations

from dataclasses import dataclass

import fast_simplification
import mujoco
import numpy as np
import trimesh

from egohtr_rl.robot import g1

# A browser in software WebGL draws the G1's 393k Menagerie triangles at a few frames per second;
# about 1200 per part (~40k in all) keeps every part recognisable.
MAX_FACES_PER_MESH = 1200
# qpos values of a joint by type (hinge and slide: 1)
QPOS_WIDTH = {int(mujoco.mjtJoint.mjJNT_FREE): 7, int(mujoco.mjtJoint.mjJNT_BALL): 4}


@dataclass(frozen=True)
class PartMesh:
    """One visual geom of the robot: its mesh in the geom frame and its material colour."""

    geom_id: int
    vertices: np.ndarray  # (V, 3) float32, geom frame
    faces: np.ndarray  # (F, 3) int32
    rgb: tuple[int, int, int]


def visual_model() -> mujoco.MjModel:
    """The Menagerie G1 with its visual meshes (no terrain), for drawing and for FK."""
    return g1.base_spec(visual=True).compile()


def robot_parts(model: mujoco.MjModel, max_faces: int = MAX_FACES_PER_MESH) -> list[PartMesh]:
    """Every mesh geom of the robot (visual group), decimated to at most ``max_faces`` triangles."""
    parts = []
    for geom_id in range(model.ngeom):
        if model.geom_type[geom_id] != mujoco.mjtGeom.mjGEOM_MESH or model.geom_bodyid[geom_id] == 0:
            continue
        mesh_id = model.geom_dataid[geom_id]
        v0, nv = model.mesh_vertadr[mesh_id], model.mesh_vertnum[mesh_id]
        f0, nf = model.mesh_faceadr[mesh_id], model.mesh_facenum[mesh_id]
        vertices = np.asarray(model.mesh_vert[v0 : v0 + nv], np.float32)
        faces = np.asarray(model.mesh_face[f0 : f0 + nf], np.int32)
        if nf > max_faces:
            vertices, faces = fast_simplification.simplify(vertices, faces, target_reduction=1.0 - max_faces / nf)
            vertices, faces = vertices.astype(np.float32), faces.astype(np.int32)
        mat = model.geom_matid[geom_id]
        rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[geom_id]
        parts.append(PartMesh(geom_id, vertices, faces, _robot_colour(float(rgba[:3].mean()))))
    return parts


def _robot_colour(grey: float) -> tuple[int, int, int]:
    """Menagerie's dark and light greys as the viewer's robot palette: dark parts stay dark, light
    ones turn steel blue, so the robot stands out from grey terrain and grid lines."""
    return (55, 58, 66) if grey < 0.45 else (86, 134, 214)


def part_poses(model: mujoco.MjModel, qpos: np.ndarray, geom_ids: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """World poses of ``geom_ids`` at each qpos frame: positions (T, G, 3) and wxyz quaternions (T, G, 4)."""
    data = mujoco.MjData(model)
    pos = np.zeros((len(qpos), len(geom_ids), 3))
    quat = np.zeros((len(qpos), len(geom_ids), 4))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for k, g in enumerate(geom_ids):
            pos[t, k] = data.geom_xpos[g]
            mujoco.mju_mat2Quat(quat[t, k], data.geom_xmat[g])
    return pos, quat


def body_positions(model: mujoco.MjModel, qpos: np.ndarray, body: str) -> np.ndarray:
    """(T, 3) world position of one body over the frames."""
    data = mujoco.MjData(model)
    body_id = model.body(body).id
    out = np.zeros((len(qpos), 3))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out[t] = data.xpos[body_id]
    return out


def retarget_qpos(qpos: np.ndarray, source: mujoco.MjModel, target: mujoco.MjModel) -> np.ndarray:
    """A trajectory of ``source``'s qpos in ``target``'s layout, joint by joint by name (the training
    variant and the visual model share joints, but nothing here assumes their order)."""
    out = np.tile(target.qpos0, (len(qpos), 1))
    for j in range(target.njnt):
        name = target.joint(j).name
        width = QPOS_WIDTH.get(int(target.jnt_type[j]), 1)
        dst, src = target.jnt_qposadr[j], source.joint(name).qposadr[0]
        out[:, dst : dst + width] = qpos[:, src : src + width]
    return out


def world_geoms(model: mujoco.MjModel) -> list[trimesh.Trimesh]:
    """The static geoms of a MuJoCo scene (the world body's boxes and meshes: the terrain pieces), in
    the world frame; planes are left to the viewer's ground grid."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    out = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != 0:
            continue
        kind = model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            mesh = trimesh.creation.box(2 * model.geom_size[g])
        elif kind == mujoco.mjtGeom.mjGEOM_MESH:
            mesh_id = model.geom_dataid[g]
            v0, nv = model.mesh_vertadr[mesh_id], model.mesh_vertnum[mesh_id]
            f0, nf = model.mesh_faceadr[mesh_id], model.mesh_facenum[mesh_id]
            mesh = trimesh.Trimesh(
                model.mesh_vert[v0 : v0 + nv].copy(), model.mesh_face[f0 : f0 + nf].copy(), process=False
            )
        else:
            continue
        pose = np.eye(4)
        pose[:3, :3] = data.geom_xmat[g].reshape(3, 3)
        pose[:3, 3] = data.geom_xpos[g]
        mesh.apply_transform(pose)
        out.append(mesh)
    return out
