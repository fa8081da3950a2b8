"""Convex pieces of a terrain mesh: convex components stay whole, others go through coacd."""

from __future__ import annotations

from dataclasses import dataclass

import coacd
import numpy as np
import trimesh

CONVEX_VOLUME_RATIO = 0.99  # component volume / hull volume above this counts as convex


@dataclass(frozen=True)
class ConvexOptions:
    """coacd settings; defaults bound the MJX cost (few hulls, few vertices each)."""

    threshold: float = 0.05  # coacd concavity threshold
    max_hulls: int = 32
    max_hull_vertices: int = 64
    seed: int = 0


def is_convex_piece(mesh: trimesh.Trimesh) -> bool:
    if not mesh.is_watertight:
        return False
    hull_volume = mesh.convex_hull.volume
    return hull_volume > 0 and abs(mesh.volume) / hull_volume > CONVEX_VOLUME_RATIO


def coacd_pieces(mesh: trimesh.Trimesh, options: ConvexOptions, max_hulls: int) -> list[trimesh.Trimesh]:
    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
        threshold=options.threshold,
        max_convex_hull=max_hulls,
        max_ch_vertex=options.max_hull_vertices,
        seed=options.seed,
    )
    return [trimesh.Trimesh(v, f, process=True) for v, f in parts]


def convex_pieces(mesh: trimesh.Trimesh, options: ConvexOptions = ConvexOptions()) -> list[trimesh.Trimesh]:
    """Convex hulls covering the mesh, at most ``options.max_hulls``."""
    components = [c for c in mesh.split(only_watertight=False) if len(c.vertices) >= 4 and c.area > 0]
    convex = [c for c in components if is_convex_piece(c)]
    rest = [c for c in components if not is_convex_piece(c)]
    pieces = [c.convex_hull for c in convex]
    budget = options.max_hulls - len(pieces)
    if rest:
        if budget <= 0:
            raise ValueError(f"{len(convex)} convex components already use the hull budget of {options.max_hulls}")
        merged = trimesh.util.concatenate(rest)
        pieces += coacd_pieces(merged, options, budget)
    return [_limit_vertices(p, options.max_hull_vertices) for p in pieces]


def _limit_vertices(hull: trimesh.Trimesh, max_vertices: int) -> trimesh.Trimesh:
    if len(hull.vertices) <= max_vertices:
        return hull
    # keep the hull's extreme points along a fixed set of directions
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(max_vertices * 4, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    keep = np.unique(np.argmax(hull.vertices @ dirs.T, axis=0))[:max_vertices]
    return trimesh.convex.convex_hull(hull.vertices[keep])
