"""G1 motion files: BeyondMimic/mjlab npz (read/write) and LAFAN1-G1 CSV (read/write)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from egohtr_rl.atomic import atomic_open
from egohtr_rl.errors import InputError
from egohtr_rl.motion.kinds import HUMAN_KINDS, kind_of, not_robot_motion
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.readers import ZIP_MAGIC, npz_arrays, read_bytes
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import motion_from_qpos, qpos_from_root_joints

NPZ_ARRAYS = ("joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w")
LAFAN_FPS = 30.0


def write_npz(path: str | Path, motion: RobotMotion) -> None:
    """BeyondMimic-compatible npz plus names, foot-contact labels and the terrain transform."""
    arrays = {name: getattr(motion, name).astype(np.float32) for name in NPZ_ARRAYS}
    with atomic_open(path) as f:
        np.savez(
            f,
            fps=np.array([motion.fps]),
            joint_names=np.array(motion.joint_names),
            body_names=np.array(motion.body_names),
            contact=motion.contact,
            terrain_transform_w=motion.terrain_transform_w,
            **arrays,
        )


def _check_shapes(data: dict, src: str) -> None:
    jp, bp = data["joint_pos"], data["body_pos_w"]
    if jp.ndim != 2 or jp.shape[0] < 1 or len(data["joint_names"]) != jp.shape[1]:
        raise InputError(src, "joint_pos", f"expected shape (T>=1, {len(data['joint_names'])} joints), got {jp.shape}")
    if bp.ndim != 3 or bp.shape[2] != 3 or bp.shape[:2] != (jp.shape[0], len(data["body_names"])):
        raise InputError(
            src, "body_pos_w", f"expected shape ({jp.shape[0]}, {len(data['body_names'])} bodies, 3), got {bp.shape}"
        )


def read_npz(path: str | Path, command: str = "this command") -> RobotMotion:
    """A G1 motion npz, read once; a human motion file or a broken archive is an ``InputError``
    naming ``command``."""
    src = str(path)
    raw = read_bytes(path, "G1 motion npz")
    data = npz_arrays(raw, src, "G1 motion npz") if raw.startswith(ZIP_MAGIC) else None
    kind = kind_of(raw[:16], None if data is None else set(data))
    if kind in HUMAN_KINDS:
        raise InputError(src, None, not_robot_motion(src, kind, command))
    if data is None:
        raise InputError(src, None, "not an .npz archive (expected a G1 motion npz)")
    return motion_from_npz_arrays(data, src)


def motion_from_npz_arrays(data: dict, src: str) -> RobotMotion:
    """This project's G1 npz layout, already read into ``data`` (``src`` names the file in errors)."""
    for key in ("fps", *NPZ_ARRAYS, "joint_names", "body_names"):
        if key not in data:
            raise InputError(src, key, "missing (BeyondMimic npz written by other tools must name joints and bodies)")
    _check_shapes(data, src)
    t = data["joint_pos"].shape[0]
    contact = data["contact"] if "contact" in data else np.zeros((t, 2), bool)
    transform = data["terrain_transform_w"] if "terrain_transform_w" in data else np.eye(4)
    fps = np.asarray(data["fps"]).reshape(-1)
    if fps.size != 1 or not np.isfinite(fps[0]) or fps[0] <= 0:
        raise InputError(src, "fps", f"expected one positive frame rate, got {fps.tolist()}")
    return RobotMotion(
        fps=float(fps[0]),
        joint_names=tuple(str(n) for n in data["joint_names"]),
        body_names=tuple(str(n) for n in data["body_names"]),
        contact=contact,
        terrain_transform_w=transform,
        source=src,
        **{k: data[k] for k in NPZ_ARRAYS},
    )


def write_lafan_csv(path: str | Path, motion: RobotMotion) -> None:
    """No header; per row ``x y z qx qy qz qw`` then 29 joint angles in Unitree SDK order."""

    joints = g1.reorder(motion.joint_pos, motion.joint_names, g1.SDK_JOINT_ORDER)
    q = motion.root_quat_w
    rows = np.hstack([motion.root_pos_w, q[:, 1:], q[:, :1], joints])
    with atomic_open(path, "w") as f:
        np.savetxt(f, rows, delimiter=",", fmt="%.6f")


def read_lafan_csv(path: str | Path, fps: float | None = None) -> RobotMotion:
    """LAFAN1-G1 CSV (30 fps unless given) -> RobotMotion, body states by FK."""
    return lafan_from_bytes(read_bytes(path, "LAFAN1-G1 CSV"), str(path), fps)


def lafan_from_bytes(data: bytes, src: str, fps: float | None = None) -> RobotMotion:
    """A LAFAN1-G1 CSV held in ``data`` (the bytes of ``src``)."""
    try:
        rows = np.loadtxt(io.StringIO(data.decode("utf-8")), delimiter=",", ndmin=2)
    except (UnicodeDecodeError, ValueError) as err:
        raise InputError(src, None, f"cannot read CSV: {err}") from None
    if rows.shape[1] != 7 + len(g1.SDK_JOINT_ORDER) or rows.shape[0] < 2:
        raise InputError(
            src, "columns", f"expected >=2 rows of 36 columns (x y z qx qy qz qw + 29 joints), got {rows.shape}"
        )
    bad = np.unique(np.argwhere(~np.isfinite(rows))[:, 0])
    if bad.size:
        raise InputError(src, "rows", f"non-finite values at row(s) {bad[:10].tolist()}")
    model = g1.kinematic_model()
    quat_wxyz = np.hstack([rows[:, 6:7], rows[:, 3:6]])
    qpos = qpos_from_root_joints(rows[:, :3], quat_wxyz, rows[:, 7:], g1.SDK_JOINT_ORDER, model)
    return motion_from_qpos(qpos, fps or LAFAN_FPS, model=model, source=src)
