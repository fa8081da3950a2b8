"""World joint positions from an array file (``.npy``, T x J x 3) plus a skeleton map's ``[source]``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egohtr_rl.errors import InputError
from egohtr_rl.motion.skeleton_map import SkeletonMap, bone_height
from egohtr_rl.motion.types import HumanMotion
from egohtr_rl.motion.units import METRES_PER_UNIT, check_height, check_unit, detect_unit, up_matrix
from egohtr_rl.readers import load_npy


def fill_nan_frames(pos: np.ndarray) -> np.ndarray:
    """Linear interpolation over frames for every non-finite joint coordinate."""
    out = pos.copy()
    t = np.arange(pos.shape[0])
    flat = out.reshape(pos.shape[0], -1)
    for c in range(flat.shape[1]):
        ok = np.isfinite(flat[:, c])
        if not ok.any():
            raise ValueError("a joint coordinate is never finite")
        flat[~ok, c] = np.interp(t[~ok], t[ok], flat[ok, c])
    return out


def check_finite(pos: np.ndarray, source: str, field: str, fill_nan: bool) -> np.ndarray:
    bad = np.unique(np.argwhere(~np.isfinite(pos))[:, 0])
    if not bad.size:
        return pos
    if not fill_nan:
        raise InputError(
            source,
            field,
            f"non-finite values at {bad.size} frame(s), first {bad[:10].tolist()}; pass --fill-nan to interpolate",
        )
    try:
        return fill_nan_frames(pos)
    except ValueError:
        raise InputError(source, field, "a joint is non-finite in every frame; cannot interpolate") from None


def load_joint_positions(
    path: str | Path,
    smap: SkeletonMap,
    fps: float | None = None,
    unit: str = "auto",
    up: str = "auto",
    fill_nan: bool = False,
) -> HumanMotion:
    src = str(path)
    if smap.source is None:
        raise InputError(
            smap.path, "source", "this skeleton map has no [source] section, needed for joint-position files"
        )
    pos = load_npy(path, "joint-position array (T, J, 3)")
    if not np.issubdtype(pos.dtype, np.number):
        raise InputError(src, "positions", f"expected numbers, got dtype {pos.dtype}")
    names = smap.source.joint_names
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[1] != len(names) or pos.shape[0] < 2:
        raise InputError(
            src, "positions", f"expected shape (T>=2, {len(names)}, 3) for skeleton '{smap.name}', got {pos.shape}"
        )
    fps = fps or smap.source.fps
    if not fps:
        raise InputError(
            src, "fps", "a joint-position file carries no frame rate; pass --fps or set [source].fps in the map"
        )
    pos = check_finite(pos.astype(np.float64), src, "positions", fill_nan)
    up = smap.source.up if up == "auto" else up
    if up == "auto":
        up = "z"
    pos = np.einsum("ij,tnj->tni", up_matrix(up, src), pos)
    # bone lengths, not head height: a clip may crouch or climb throughout
    height = bone_height(HumanMotion(fps=float(fps), joint_names=names, pos_w=pos, source=src), smap)
    unit = smap.source.unit if unit == "auto" else unit
    if unit == "auto":
        unit = detect_unit(height, src)
    else:
        check_unit(unit, src)
        check_height(height * METRES_PER_UNIT[unit], src, unit)
    return HumanMotion(fps=float(fps), joint_names=names, pos_w=pos * METRES_PER_UNIT[unit], source=src)
