"""Other tools' G1 motion files -> qpos: holosoma/OmniRetarget npz and GMR pickles.

Both carry the root pose and 29 joint angles; bodies and velocities are recomputed by FK
(``g1motion.convert``). Joints are looked up by name where the file names them, else Unitree SDK order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egohtr_rl.errors import InputError
from egohtr_rl.readers import data_pickle, read_bytes
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import qpos_from_root_joints

N_JOINTS = len(g1.SDK_JOINT_ORDER)
GMR_KEYS = ("fps", "root_pos", "root_rot", "dof_pos")


def _fps(value, src: str, field: str) -> float:
    fps = np.asarray(value, dtype=np.float64).reshape(-1)
    if fps.size != 1 or not np.isfinite(fps[0]) or fps[0] <= 0:
        raise InputError(src, field, f"expected one positive frame rate, got {fps.tolist()}")
    return float(fps[0])


def _array(value, src: str, field: str, shape: tuple) -> np.ndarray:
    """A finite float array whose shape matches ``shape`` (None: any length, at least 2 frames)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(src, field, f"expected a numeric array of shape {shape}") from None
    if arr.ndim != len(shape) or arr.shape[0] < 2 or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        want = "(" + ", ".join("T>=2" if s is None else str(s) for s in shape) + ")"
        raise InputError(src, field, f"expected shape {want}, got {arr.shape}")
    bad = np.unique(np.argwhere(~np.isfinite(arr))[:, 0])
    if bad.size:
        raise InputError(src, field, f"non-finite values at frame(s) {bad[:10].tolist()}")
    return arr


def _joint_names(data: dict, src: str) -> tuple[str, ...]:
    """The file's 29 actuated joint names (a leading root name dropped), or the SDK order if absent."""
    if "joint_names" not in data:
        return g1.SDK_JOINT_ORDER
    names = tuple(str(n) for n in np.asarray(data["joint_names"]).reshape(-1))
    names = tuple(n for n in names if n != g1.ROOT_JOINT)
    known = set(g1.SDK_JOINT_ORDER)
    unknown = [n for n in names if n not in known]
    if unknown or len(set(names)) != N_JOINTS or len(names) != N_JOINTS:
        raise InputError(
            src, "joint_names", f"expected the 29 G1 joint names once each, got {len(names)} (unknown: {unknown[:5]})"
        )
    return names


def is_holosoma_npz(data: dict) -> bool:
    """Root pose inside ``joint_pos``: 7 + 29 columns (this project's npz has 29)."""
    jp = data.get("joint_pos")
    return jp is not None and jp.ndim == 2 and jp.shape[1] == 7 + N_JOINTS


def holosoma_qpos(data: dict, src: str) -> tuple[np.ndarray, float]:
    """(T, nq) qpos and fps from a holosoma/OmniRetarget npz: ``joint_pos`` = root xyz, quat wxyz, 29 joints."""
    if "fps" not in data:
        raise InputError(src, "fps", "missing (holosoma npz must carry its frame rate)")
    jp = _array(data["joint_pos"], src, "joint_pos", (None, 7 + N_JOINTS))
    if "joint_vel" in data:
        _array(data["joint_vel"], src, "joint_vel", (jp.shape[0], 6 + N_JOINTS))
    return qpos_from_root_joints(jp[:, :3], jp[:, 3:7], jp[:, 7:], _joint_names(data, src)), _fps(
        data["fps"], src, "fps"
    )


def gmr_qpos(obj: dict, src: str) -> tuple[np.ndarray, float]:
    """(T, nq) qpos and fps from a GMR pickle: ``root_pos`` (T, 3), ``root_rot`` (T, 4) xyzw, ``dof_pos`` (T, 29)."""
    for key in GMR_KEYS:
        if key not in obj:
            raise InputError(src, key, f"missing (a GMR pickle has {list(GMR_KEYS)})")
    pos = _array(obj["root_pos"], src, "root_pos", (None, 3))
    rot = _array(obj["root_rot"], src, "root_rot", (len(pos), 4))
    dof = _array(obj["dof_pos"], src, "dof_pos", (len(pos), N_JOINTS))
    if np.any(np.linalg.norm(rot, axis=1) < 1e-6):
        raise InputError(src, "root_rot", "zero-length quaternion")
    quat_wxyz = np.hstack([rot[:, 3:4], rot[:, :3]])
    return qpos_from_root_joints(pos, quat_wxyz, dof, _joint_names(obj, src)), _fps(obj["fps"], src, "fps")


def read_gmr_pickle(path: str | Path) -> tuple[np.ndarray, float]:
    """A GMR pickle file; see ``gmr_from_bytes``."""
    return gmr_from_bytes(read_bytes(path, "GMR motion pickle"), path)


def gmr_from_bytes(data: bytes, path: str | Path) -> tuple[np.ndarray, float]:
    """(qpos, fps) of a GMR pickle held in ``data``, unpickled as plain data only: a pickle that would
    build any other object (and so could run code) is refused."""
    obj = data_pickle(data, path, "GMR motion pickle")
    if not isinstance(obj, dict):
        raise InputError(
            path, None, f"not a GMR motion pickle: expected a dict with {list(GMR_KEYS)}, got {type(obj).__name__}"
        )
    return gmr_qpos(obj, str(path))
