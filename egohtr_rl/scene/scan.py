"""Pure-JAX height scans: a yaw-aligned grid of points around the pelvis, sampled bilinearly."""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from egohtr_rl.scene.heightmap import bilinear


@dataclass(frozen=True)
class ScanPattern:
    """A grid of ``size_m`` (length along heading, width) at ``spacing_m``, centred on the pelvis."""

    size_m: tuple[float, float] = (1.6, 1.0)
    spacing_m: float = 0.1

    def offsets_b(self) -> np.ndarray:
        """(N, 2) point offsets in the yaw frame (x forward, y left), x-major order."""
        nx = int(round(self.size_m[0] / self.spacing_m)) + 1
        ny = int(round(self.size_m[1] / self.spacing_m)) + 1
        xs = (np.arange(nx) - (nx - 1) / 2) * self.spacing_m
        ys = (np.arange(ny) - (ny - 1) / 2) * self.spacing_m
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        return np.column_stack([gx.ravel(), gy.ravel()])

    @property
    def num_points(self) -> int:
        return len(self.offsets_b())


def sample_bilinear(
    heights_m: jnp.ndarray, origin_w: jnp.ndarray, resolution_m: float, xy_w: jnp.ndarray
) -> jnp.ndarray:
    """Heights at world points (..., 2) in JAX: ``heightmap.bilinear`` on jax.numpy."""
    return bilinear(heights_m, origin_w, resolution_m, xy_w, xp=jnp)


def scan_points_w(pos_w: jnp.ndarray, yaw_rad: jnp.ndarray, offsets_b: jnp.ndarray) -> jnp.ndarray:
    """World xy of the scan points for a body at ``pos_w`` (..., 3) heading ``yaw_rad`` (...)."""
    c, s = jnp.cos(yaw_rad)[..., None], jnp.sin(yaw_rad)[..., None]
    x = pos_w[..., None, 0] + c * offsets_b[:, 0] - s * offsets_b[:, 1]
    y = pos_w[..., None, 1] + s * offsets_b[:, 0] + c * offsets_b[:, 1]
    return jnp.stack([x, y], axis=-1)


def height_scan(heights_m, origin_w, resolution_m, pos_w, yaw_rad, offsets_b) -> jnp.ndarray:
    """Body height above the terrain at each scan point (..., N), metres."""
    h = sample_bilinear(heights_m, origin_w, resolution_m, scan_points_w(pos_w, yaw_rad, offsets_b))
    return pos_w[..., None, 2] - h
