"""A task's reference motion from any G1 layout: this project's npz as is, a peer format (LAFAN1-G1
CSV, holosoma npz, GMR pickle) converted on first use and cached by content.

The cache key covers the motion file's bytes, the terrain mesh's bytes (missing contact labels are
derived against it) and the conversion rate, so an edited input is converted again.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from egohtr_rl.cache import cache_base
from egohtr_rl.g1motion.convert import TRAIN_FPS, convert_g1_motion, warn_identity_transform
from egohtr_rl.g1motion.detect import FORMATS, read_g1_file
from egohtr_rl.g1motion.robot_io import motion_from_npz_arrays, read_npz, write_npz
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.scene.mesh import load_mesh


def _digest(motion_bytes: bytes, terrain_mesh: Path | None) -> str:
    h = hashlib.sha256(f"fps={TRAIN_FPS}".encode())
    h.update(motion_bytes)
    h.update(b"|" if terrain_mesh is None else Path(terrain_mesh).read_bytes())
    return h.hexdigest()[:20]


def converted_path(path: Path, terrain_mesh: Path | None, motion_bytes: bytes | None = None) -> Path:
    """Where the converted copy of ``path`` (whose bytes are ``motion_bytes``, if already read) lives in the cache."""
    data = Path(path).read_bytes() if motion_bytes is None else motion_bytes
    return cache_base() / "motions" / f"{Path(path).stem}-{_digest(data, terrain_mesh)}.npz"


def load_reference(path: str | Path, terrain_mesh: str | Path | None = None) -> RobotMotion:
    """The G1 reference at ``path``; a peer format is converted (bodies by FK, 50 fps, contact labels
    derived from the feet against ``terrain_mesh`` if the file has none) and cached. A motion without
    a terrain transform used with a terrain mesh gets a one-line warning: the identity is assumed."""
    path = Path(path)
    f = read_g1_file(path)  # the one read of the file
    if terrain_mesh is not None and "terrain_transform_w" not in (f.arrays or {}):
        warn_identity_transform(f"({FORMATS[f.format]} reference)", path, terrain_mesh)
    if f.format == "project_npz":
        return motion_from_npz_arrays(f.arrays, str(path))
    cached = converted_path(path, None if terrain_mesh is None else Path(terrain_mesh), f.data)
    if cached.is_file():
        return read_npz(cached)
    mesh = None if terrain_mesh is None else load_mesh(terrain_mesh)
    motion = convert_g1_motion(f, terrain_mesh=mesh).motion
    write_npz(cached, motion)
    return motion
