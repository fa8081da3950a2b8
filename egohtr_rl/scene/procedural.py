"""Procedural terrains: the paper's sparse cases (stepping stones, beam) and rough ground for benchmarks."""

from __future__ import annotations

import numpy as np
import trimesh


def box(center, size) -> trimesh.Trimesh:
    """An axis-aligned box mesh: ``center`` (3,) and ``size`` (3,) extents, m."""
    return trimesh.creation.box(extents=size, transform=trimesh.transformations.translation_matrix(center))


def stepping_stones(
    num_stones: int = 8,
    stone_size_m: float = 0.3,
    gap_m: float = 0.2,
    height_m: float = 0.3,
    lateral_jitter_m: float = 0.08,
    platform_m: float = 1.0,
    seed: int = 0,
) -> trimesh.Trimesh:
    """Start platform, a row of square stones along +x with gaps, end platform; all ``height_m`` tall on z=0."""
    rng = np.random.default_rng(seed)
    parts = [box([-platform_m / 2, 0, height_m / 2], [platform_m, 1.0, height_m])]
    x = gap_m + stone_size_m / 2
    for _ in range(num_stones):
        y = rng.uniform(-lateral_jitter_m, lateral_jitter_m)
        parts.append(box([x, y, height_m / 2], [stone_size_m, stone_size_m, height_m]))
        x += stone_size_m + gap_m
    parts.append(box([x - stone_size_m / 2 + platform_m / 2, 0, height_m / 2], [platform_m, 1.0, height_m]))
    return trimesh.util.concatenate(parts)


def beam(
    length_m: float = 3.0, width_m: float = 0.15, height_m: float = 0.3, platform_m: float = 1.0
) -> trimesh.Trimesh:
    """A narrow beam between two platforms along +x, standing on z=0."""
    return trimesh.util.concatenate(
        [
            box([-platform_m / 2, 0, height_m / 2], [platform_m, 1.0, height_m]),
            box([length_m / 2, 0, height_m / 2], [length_m, width_m, height_m]),
            box([length_m + platform_m / 2, 0, height_m / 2], [platform_m, 1.0, height_m]),
        ]
    )


def rough_ground(
    size_m: float = 20.0, num_faces: int = 1_000_000, amplitude_m: float = 0.15, seed: int = 0
) -> trimesh.Trimesh:
    """A scanned-looking open surface: a grid heightfield with smooth noise, about ``num_faces`` triangles."""
    n = int(np.sqrt(num_faces / 2)) + 1
    rng = np.random.default_rng(seed)
    xs = np.linspace(-size_m / 2, size_m / 2, n)
    gx, gy = np.meshgrid(xs, xs)
    z = np.zeros_like(gx)
    for k in (0.3, 0.7, 1.9):
        phase = rng.uniform(0, 2 * np.pi, 2)
        z += amplitude_m / k * np.sin(k * gx + phase[0]) * np.cos(k * gy + phase[1]) / 3
    z += rng.normal(scale=0.005, size=z.shape)
    verts = np.column_stack([gx.ravel(), gy.ravel(), z.ravel()])
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])])
    return trimesh.Trimesh(verts, faces, process=False)


def slab_and_ramp(
    slab_size_m: float = 15.0,
    slab_thickness_m: float = 0.04,
    ramp_length_m: float = 2.0,
    ramp_width_m: float = 1.5,
    ramp_height_m: float = 0.3,
    ramp_start_x_m: float = 1.0,
    platform_m: float = 1.0,
) -> trimesh.Trimesh:
    """A thin ground slab (top at z = 0, ``slab_size_m`` square) and on it a ramp rising along +x into a
    platform at ``ramp_height_m`` (one convex trapezoidal prism): a scanned floor as a thin solid,
    larger than any clip's crop."""
    slab = box([0.0, 0.0, -slab_thickness_m / 2], [slab_size_m, slab_size_m, slab_thickness_m])
    x0, x1, x2, w, h = (
        ramp_start_x_m,
        ramp_start_x_m + ramp_length_m,
        ramp_start_x_m + ramp_length_m + platform_m,
        ramp_width_m / 2,
        ramp_height_m,
    )
    profile = [(x0, 0.0), (x2, 0.0), (x2, h), (x1, h)]  # x, z
    ramp = trimesh.convex.convex_hull(np.array([(x, y, z) for x, z in profile for y in (-w, w)]))
    return trimesh.util.concatenate([slab, ramp])
