"""A task's reference motion from any G1 layout: this project's npz as is, a peer format (LAFAN1-G1
CSV, holosoma npz, GMR pickle) converted on first use and cached by content.

The cache key covers the motion file's bytes, the terrain mesh's bytes (missing contact labels are
derived against it) and the conversion rate, so an edited input is converted again.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from egohtr_rl.cache import cache_base
from egohtr_rl.motion.convert import FORMATS, TRAIN_FPS, convert_g1_motion, detect_format, warn_identity_transform
from egohtr_rl.motion.robot_io import read_npz, write_npz
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.readers import npz_keys


def _digest(*paths: Path | None) -> str:
    h = hashlib.sha256(f"fps={TRAIN_FPS}".encode())
    for p in paths:
        h.update(b"|" if p is None else Path(p).read_bytes())
    return h.hexdigest()[:20]


def converted_path(path: Path, terrain_mesh: Path | None) -> Path:
    """Where the converted copy of ``path`` lives in the cache."""
    return cache_base() / "motions" / f"{Path(path).stem}-{_digest(path, terrain_mesh)}.npz"


def load_reference(path: str | Path, terrain_mesh: str | Path | None = None) -> RobotMotion:
    """The G1 reference at ``path``; a peer format is converted (bodies by FK, 50 fps, contact labels
    derived from the feet against ``terrain_mesh`` if the file has none) and cached. A motion without
    a terrain transform used with a terrain mesh gets a one-line warning: the identity is assumed."""
    path = Path(path)
    fmt = detect_format(path)
    if terrain_mesh is not None and "terrain_transform_w" not in (npz_keys(path) or set()):
        warn_identity_transform(f"({FORMATS[fmt]} reference)", path, terrain_mesh)
    if fmt == "project_npz":
        return read_npz(path)
    cached = converted_path(path, None if terrain_mesh is None else Path(terrain_mesh))
    if cached.is_file():
        return read_npz(cached)
    from egohtr_rl.scene.mesh import load_mesh

    mesh = None if terrain_mesh is None else load_mesh(terrain_mesh)
    motion = convert_g1_motion(path, terrain_mesh=mesh).motion
    write_npz(cached, motion)
    return motion
