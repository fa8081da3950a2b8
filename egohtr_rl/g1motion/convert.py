"""Any G1 motion file -> this project's ``RobotMotion`` at the training rate.

Layouts, detected from the contents (``detect``): this project's npz, holosoma/OmniRetarget npz, GMR
pickle and LAFAN1-G1 CSV. Bodies and velocities come from MuJoCo FK after resampling; contact labels missing
from the file are derived from the feet (``foot_contacts``).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import trimesh

from egohtr_rl.g1motion.detect import G1File, read_g1_file
from egohtr_rl.g1motion.foot_contacts import derive_foot_contacts
from egohtr_rl.g1motion.peer_formats import gmr_from_bytes, holosoma_qpos
from egohtr_rl.g1motion.robot_io import lafan_from_bytes, motion_from_npz_arrays
from egohtr_rl.motion.resample import resample_qpos, sample_times
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import motion_from_qpos, qpos_from_motion

TRAIN_FPS = 50.0


@dataclass(frozen=True)
class Converted:
    motion: RobotMotion
    format: str  # a key of detect.FORMATS
    contacts_derived: bool  # the file had no contact labels
    has_terrain_transform: bool  # the file carried terrain_transform_w (else identity)


def warn_identity_transform(command: str, motion_path: str | Path, mesh_path: str | Path) -> None:
    """The one-line warning for a motion without ``terrain_transform_w`` used with a terrain mesh."""

    print(
        f"egohtr-rl {command}: warning: {motion_path} has no terrain_transform_w; the identity is assumed for "
        f"{mesh_path}",
        file=sys.stderr,
    )


def _qpos(f: G1File, fps: float | None) -> tuple[np.ndarray, float, RobotMotion | None]:
    model = g1.kinematic_model()
    src = str(f.path)
    if f.format == "project_npz":
        own = motion_from_npz_arrays(f.arrays, src)
        return qpos_from_motion(own, model), fps or own.fps, own
    if f.format == "holosoma_npz":
        qpos, file_fps = holosoma_qpos(f.arrays, src)
    elif f.format == "gmr_pickle":
        qpos, file_fps = gmr_from_bytes(f.data, f.path)
    else:
        lafan = lafan_from_bytes(f.data, src, fps)
        return qpos_from_motion(lafan, model), lafan.fps, None
    return qpos, fps or file_fps, None


def convert_g1_motion(
    source: str | Path | G1File,
    fps: float | None = None,
    terrain_mesh: trimesh.Trimesh | None = None,
    fps_out: float = TRAIN_FPS,
    terrain_transform_w: np.ndarray | None = None,
) -> Converted:
    """Read any G1 layout (a path, or a file ``read_g1_file`` has read), resample to ``fps_out`` and
    recompute bodies by FK.

    fps: the input's frame rate if it differs from the file's (LAFAN1 CSV: 30 unless given).
    terrain_mesh: the terrain in its own frame (the file's terrain_transform_w, else identity, maps it into
    the motion's world), for deriving missing contact labels; without one the floor is z = 0.
    terrain_transform_w: the 4x4 terrain mesh -> motion world transform, replacing the file's own.
    """
    f = source if isinstance(source, G1File) else read_g1_file(source)
    path, fmt = f.path, f.format
    qpos, fps_in, own = _qpos(f, fps)
    model = g1.kinematic_model()
    adr = model.joint(g1.ROOT_JOINT).qposadr[0]
    qpos_out = resample_qpos(qpos, slice(adr + 3, adr + 7), fps_in, fps_out)
    keys = set(f.arrays) if own is not None else set()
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
