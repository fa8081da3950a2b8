"""Similarity / rigid alignment of point sets (Umeyama 1991), batched over frames."""

from __future__ import annotations

import numpy as np


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """Scale s, rotation R, translation t minimising ||dst - (s R src + t)||^2; src, dst (N, 3)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    u, d, vt = np.linalg.svd(cov)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1
    rot = u @ sign @ vt
    var_s = np.sum(xs**2) / len(src)
    scale = float(np.trace(np.diag(d) @ sign) / var_s) if with_scale and var_s > 0 else 1.0
    return scale, rot, mu_d - scale * rot @ mu_s


def apply_similarity(points: np.ndarray, scale: float, rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    return scale * points @ rot.T + trans


def align_to(src: np.ndarray, dst: np.ndarray, fit: slice | None = None, with_scale: bool = True) -> np.ndarray:
    """Align the whole sequence ``src`` (T, J, 3) to ``dst`` by one transform fitted on frames ``fit``."""
    fit = fit or slice(None)
    s, r, t = umeyama(src[fit].reshape(-1, 3), dst[fit].reshape(-1, 3), with_scale)
    return apply_similarity(src, s, r, t)


def procrustes_per_frame(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Each frame of ``src`` (T, J, 3) aligned to the same frame of ``dst`` with its own similarity."""
    out = np.empty_like(src)
    for i in range(len(src)):
        out[i] = apply_similarity(src[i], *umeyama(src[i], dst[i]))
    return out
