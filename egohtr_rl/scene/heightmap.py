"""Top-surface heightmaps: baked by vertical ray casts, sampled bilinearly (NumPy and pure JAX)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from egohtr_rl.atomic import atomic_open
from egohtr_rl.errors import InputError
from egohtr_rl.scene.heights import top_heights

RAY_BATCH = 200_000


@dataclass(frozen=True)
class Heightmap:
    """heights_m[iy, ix] is the surface height at origin_w + (ix, iy) * resolution_m."""

    heights_m: np.ndarray  # (ny, nx)
    origin_w: np.ndarray  # (2,) x, y of cell (0, 0)
    resolution_m: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights_m.shape

    def save(self, path: str | Path) -> None:
        with atomic_open(path) as f:
            np.savez(
                f,
                heights_m=self.heights_m.astype(np.float32),
                origin_w=self.origin_w,
                resolution_m=np.array(self.resolution_m),
            )

    @staticmethod
    def load(path: str | Path) -> "Heightmap":
        try:
            with np.load(path) as d:
                return Heightmap(
                    np.asarray(d["heights_m"], np.float64),
                    np.asarray(d["origin_w"], np.float64),
                    float(d["resolution_m"]),
                )
        except (OSError, KeyError, ValueError) as err:
            raise InputError(path, None, f"not a heightmap npz (heights_m, origin_w, resolution_m): {err}") from None


def bake(mesh: trimesh.Trimesh, bounds_xy: np.ndarray, resolution_m: float, floor_z_m: float | None) -> Heightmap:
    """Ray-cast the top surface on a regular grid covering ``bounds_xy`` ((2, 2): min, max)."""
    lo, hi = np.asarray(bounds_xy, dtype=np.float64)
    nx = int(np.ceil((hi[0] - lo[0]) / resolution_m)) + 1
    ny = int(np.ceil((hi[1] - lo[1]) / resolution_m)) + 1
    xs = lo[0] + np.arange(nx) * resolution_m
    ys = lo[1] + np.arange(ny) * resolution_m
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    out = np.concatenate([top_heights(mesh, pts[i : i + RAY_BATCH], floor_z_m) for i in range(0, len(pts), RAY_BATCH)])
    return Heightmap(out.reshape(ny, nx), lo.copy(), float(resolution_m))


def bilinear(heights_m, origin_w, resolution_m: float, xy_w, xp=np):
    """Bilinear heights at (..., 2) world points of the grid ``heights_m[iy, ix]`` at ``origin_w + (ix, iy)
    * resolution_m``, clamped to the grid edge outside it. ``xp`` is numpy or jax.numpy (pure either way)."""
    ny, nx = heights_m.shape
    u = xp.clip((xy_w[..., 0] - origin_w[0]) / resolution_m, 0.0, nx - 1.0)
    v = xp.clip((xy_w[..., 1] - origin_w[1]) / resolution_m, 0.0, ny - 1.0)
    x0 = xp.minimum(xp.floor(u).astype(xp.int32), nx - 2)
    y0 = xp.minimum(xp.floor(v).astype(xp.int32), ny - 2)
    fx, fy = u - x0, v - y0
    h = heights_m
    return (
        h[y0, x0] * (1 - fx) * (1 - fy)
        + h[y0, x0 + 1] * fx * (1 - fy)
        + h[y0 + 1, x0] * (1 - fx) * fy
        + h[y0 + 1, x0 + 1] * fx * fy
    )


def sample_np(hm: Heightmap, xy: np.ndarray) -> np.ndarray:
    """Bilinear heights of ``hm`` at (..., 2) world points (NumPy)."""
    return bilinear(hm.heights_m, hm.origin_w, hm.resolution_m, xy)
