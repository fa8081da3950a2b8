"""Load a scene mesh (OBJ/MTL, PLY, STL, GLB) with trimesh, check and repair it, apply a transform."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import trimesh

from egohtr_rl.errors import InputError
from egohtr_rl.readers import head, load_npy

SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")
# Scene extents that suggest the mesh is not in metres.
MAX_PLAUSIBLE_EXTENT_M = 500.0


def check_transform(transform: np.ndarray, source: str, field: str = "transform") -> np.ndarray:
    t = np.asarray(transform, dtype=np.float64)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise InputError(source, field, f"expected a finite 4x4 matrix, got shape {t.shape}")
    if not np.allclose(t[3], [0, 0, 0, 1]):
        raise InputError(source, field, "last row must be [0, 0, 0, 1]")
    if abs(np.linalg.det(t[:3, :3])) < 1e-9:
        raise InputError(source, field, "the 3x3 part is singular")
    return t


def load_transform(path: str | Path) -> np.ndarray:
    """A 4x4 alignment from a ``.npy`` array or a whitespace-separated ``.txt``."""

    suffix = Path(path).suffix.lower()
    if suffix == ".npy":
        return check_transform(load_npy(path, "4x4 transform"), str(path))
    if suffix != ".txt":
        raise InputError(path, None, f"unsupported transform file '{suffix}', expected .npy or .txt (4x4 matrix)")
    if not head(path).strip():
        raise InputError(path, None, "empty file (expected a 4x4 transform)")
    try:
        t = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError, UnicodeDecodeError) as err:
        raise InputError(path, None, f"cannot read transform (expected 4 rows of 4 numbers): {err}") from None
    return check_transform(t, str(path))


def load_mesh(path: str | Path, transform: np.ndarray | None = None) -> trimesh.Trimesh:
    """One triangle mesh in world coordinates (metres, z-up), cleaned.

    NaN vertices and degenerate or duplicate faces are removed with a warning; an empty result,
    an unreadable file or an implausible extent is an ``InputError``.
    """
    path = Path(path)
    src = str(path)
    if path.suffix.lower() not in SUFFIXES:
        raise InputError(src, None, f"unsupported mesh format '{path.suffix}', expected one of {list(SUFFIXES)}")
    if not path.is_file():
        raise InputError(src, None, "mesh file not found")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as err:  # trimesh raises many types for broken files
        raise InputError(src, None, f"cannot read mesh: {err}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(src, "faces", "the mesh is empty")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces)
    mesh = clean_mesh(vertices, faces, src)
    if transform is not None:
        mesh.apply_transform(check_transform(transform, src))
    extent = float(np.max(mesh.extents))
    if extent > MAX_PLAUSIBLE_EXTENT_M:
        raise InputError(
            src,
            "vertices",
            f"extent {extent:.0f} is implausible for metres; convert the mesh or pass a scaling transform",
        )
    return mesh


def clean_mesh(vertices: np.ndarray, faces: np.ndarray, src: str) -> trimesh.Trimesh:
    finite = np.all(np.isfinite(vertices), axis=1)
    good_faces = np.all(finite[faces], axis=1)
    if not good_faces.all():
        warnings.warn(f"{src}: dropped {int((~good_faces).sum())} faces with non-finite vertices", stacklevel=3)
    mesh = trimesh.Trimesh(np.where(finite[:, None], vertices, 0.0), faces[good_faces], process=True)
    before = len(mesh.faces)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) < before:
        warnings.warn(f"{src}: removed {before - len(mesh.faces)} degenerate or duplicate faces", stacklevel=3)
    if len(mesh.faces) == 0:
        raise InputError(src, "faces", "no valid faces left after removing degenerate and non-finite ones")
    return mesh
