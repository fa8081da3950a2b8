"""Top-surface heights of a mesh by vertical ray casts (trimesh, rtree)."""

from __future__ import annotations

import numpy as np
import trimesh


def top_heights(mesh: trimesh.Trimesh, xy: np.ndarray, floor_z: float | None = 0.0) -> np.ndarray:
    """Highest surface z under each (x, y) (N, 2); ``floor_z`` where no face is hit (NaN if None)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    top = mesh.bounds[1, 2] + 1.0
    origins = np.column_stack([xy, np.full(len(xy), top)])
    dirs = np.tile([0.0, 0.0, -1.0], (len(xy), 1))
    locs, idx, _ = mesh.ray.intersects_location(origins, dirs, multiple_hits=False)
    out = np.full(len(xy), np.nan)
    if len(idx):
        out[idx] = np.asarray(locs).reshape(-1, 3)[:, 2]
    if floor_z is not None:
        out = np.where(np.isnan(out), floor_z, np.maximum(out, floor_z))
    return out
