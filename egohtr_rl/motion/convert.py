"""Any G1 motion file -> this project's ``RobotMotion`` at the training rate.

Layouts, detected from the contents: this project's npz, holosoma/OmniRetarget npz, GMR pickle and
LAFAN1-G1 CSV. Bodies and velocities come from MuJoCo FK after resampling; contact labels missing
from the file are derived from the feet (``foot_contacts``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import trimesh

from egohtr_rl.errors import InputError
from egohtr_rl.motion.foot_contacts import derive_foot_contacts
from egohtr_rl.motion.kinds import HUMAN_KINDS, file_kind, not_robot_motion
from egohtr_rl.motion.peer_formats import holosoma_qpos, is_holosoma_npz, read_gmr_pickle
from egohtr_rl.motion.resample import resample_qpos, sample_times
from egohtr_rl.motion.robot_io import read_lafan_csv, read_npz
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.readers import ZIP_MAGIC, head, load_npz, npz_keys
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import motion_from_qpos, qpos_from_motion

TRAIN_FPS = 50.0
PICKLE_MAGIC = b"\x80"
FORMATS = {
    "project_npz": "this project's G1 npz",
    "holosoma_npz": "holosoma/OmniRetarget npz",
    "gmr_pickle": "GMR pickle",
    "lafan_csv": "LAFAN1-G1 CSV",
}


@dataclass(frozen=True)
class Converted:
    motion: RobotMotion
    format: str  # a key of FORMATS
    contacts_derived: bool  # the file had no contact labels
    has_terrain_transform: bool  # the file carried terrain_transform_w (else identity)


def warn_identity_transform(command: str, motion_path: str | Path, mesh_path: str | Path) -> None:
    """The one-line warning for a motion without ``terrain_transform_w`` used with a terrain mesh."""
    import sys

    print(f"egohtr-rl {command}: warning: {motion_path} has no terrain_transform_w; the identity is assumed for {mesh_path}", file=sys.stderr)


def detect_format(path: str | Path) -> str:
    """A key of ``FORMATS`` from the file's bytes and array shapes; a human or unknown file is an ``InputError``."""
    start = head(path, 16)
    if start.startswith(PICKLE_MAGIC):
        return "gmr_pickle"
    kind = file_kind(path)
    if kind in HUMAN_KINDS:
        raise InputError(path, None, not_robot_motion(path, kind, "convert"))
    if start.startswith(ZIP_MAGIC):
        data = load_npz(path, "G1 motion npz")
        if is_holosoma_npz(data):
            return "holosoma_npz"
        if "joint_pos" in data and "body_pos_w" in data:
            return "project_npz"
        raise InputError(path, "joint_pos", f"expected joint_pos of 29 (this project) or 7 + 29 (holosoma) columns; arrays {sorted(data)}")
    return "lafan_csv"


def _qpos(path: Path, fmt: str, fps: float | None) -> tuple[np.ndarray, float, RobotMotion | None]:
    model = g1.kinematic_model()
    if fmt == "project_npz":
        own = read_npz(path, "convert")
        return qpos_from_motion(own, model), fps or own.fps, own
    if fmt == "holosoma_npz":
        qpos, file_fps = holosoma_qpos(load_npz(path, "holosoma npz"), str(path))
    elif fmt == "gmr_pickle":
        qpos, file_fps = read_gmr_pickle(path)
    else:
        lafan = read_lafan_csv(path, fps)
        return qpos_from_motion(lafan, model), lafan.fps, None
    return qpos, fps or file_fps, None


def convert_g1_motion(
    path: str | Path, fps: float | None = None, terrain_mesh: trimesh.Trimesh | None = None, fps_out: float = TRAIN_FPS,
    terrain_transform_w: np.ndarray | None = None,
) -> Converted:
    """Read any G1 layout, resample to ``fps_out`` and recompute bodies by FK.

    fps: the input's frame rate if it differs from the file's (LAFAN1 CSV: 30 unless given).
    terrain_mesh: the terrain in its own frame (the file's terrain_transform_w, else identity, maps it into
    the motion's world), for deriving missing contact labels; without one the floor is z = 0.
    terrain_transform_w: the 4x4 terrain mesh -> motion world transform, replacing the file's own.
    """
    path = Path(path)
    fmt = detect_format(path)
    qpos, fps_in, own = _qpos(path, fmt, fps)
    model = g1.kinematic_model()
    adr = model.joint(g1.ROOT_JOINT).qposadr[0]
    qpos_out = resample_qpos(qpos, slice(adr + 3, adr + 7), fps_in, fps_out)
    keys = (npz_keys(path) or set()) if own is not None else set()
    has_contact = "contact" in keys
    transform = own.terrain_transform_w if own is not None else np.eye(4)
    if terrain_transform_w is not None:
        transform = np.asarray(terrain_transform_w, np.float64)
    motion = motion_from_qpos(qpos_out, fps_out, terrain_transform_w=transform, model=model, source=str(path))
    if has_contact:
        nearest = np.rint(sample_times(len(qpos), fps_in, fps_out) * fps_in).astype(int)
        contact = own.contact[np.minimum(nearest, len(qpos) - 1)]
    else:
        terrain_w = None if terrain_mesh is None else terrain_mesh.copy().apply_transform(transform)
        contact = derive_foot_contacts(motion, terrain_w)
    has_transform = "terrain_transform_w" in keys or terrain_transform_w is not None
    return Converted(replace(motion, contact=contact), fmt, not has_contact, has_transform)
