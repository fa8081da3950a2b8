"""The scene stage: mesh (+ alignment, + the clip's footprint) -> Terrain, cached on disk by content."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import fast_simplification
import mujoco
import numpy as np
import trimesh
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection

from egohtr_rl.atomic import write_json
from egohtr_rl.cache import cache_base
from egohtr_rl.errors import InputError
from egohtr_rl.robot import g1
from egohtr_rl.scene.convex import ConvexOptions, convex_pieces
from egohtr_rl.scene.heightmap import Heightmap, bake, sample_np
from egohtr_rl.scene.heights import top_heights
from egohtr_rl.scene.mesh import load_mesh
from egohtr_rl.scene.mjcf import BoxGeom

CACHE_VERSION = "1+cut-slabs"
BOX_VOLUME_TOLERANCE = 0.01


@dataclass(frozen=True)
class CropOptions:
    margin_m: float = 0.75  # around the clip's root and feet footprint
    below_m: float = 1.0  # height band: from the lowest foot minus this...
    above_m: float = 2.5  # ...to the highest root plus this
    max_extent_m: float = 40.0  # without a motion: the mesh, centred, at most this wide
    max_faces: int = 100_000  # simplified (fast-simplification) above this after cropping


@dataclass(frozen=True)
class SceneOptions:
    convex: ConvexOptions = field(default_factory=ConvexOptions)
    crop: CropOptions = field(default_factory=CropOptions)
    heightmap_resolution_m: float = 0.02
    boxes_as_primitives: bool = True
    report_samples: int = 100_000


@dataclass(frozen=True)
class Footprint:
    """Where a clip goes, in the terrain's world: xy bounds of root and feet, foot and root heights."""

    xy_min: tuple[float, float]
    xy_max: tuple[float, float]
    z_min: float
    z_max: float


@dataclass(frozen=True)
class Terrain:
    hulls: list[trimesh.Trimesh]
    boxes: list[BoxGeom]
    floor_z_m: float
    heightmap: Heightmap
    bounds_w: np.ndarray  # (2, 3)
    report: dict


def footprint_from_motion(motion) -> Footprint:
    idx = [motion.body_index(b) for b in (g1.ROOT_BODY, *g1.FOOT_BODIES)]
    pts = motion.body_pos_w[:, idx].reshape(-1, 3)
    feet = motion.body_pos_w[:, idx[1:]].reshape(-1, 3)
    return Footprint(
        tuple(pts[:, :2].min(0)), tuple(pts[:, :2].max(0)), float(feet[:, 2].min()), float(pts[:, 2].max())
    )


def crop(mesh: trimesh.Trimesh, fp: Footprint | None, options: CropOptions) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Faces overlapping the footprint box (+ margin) and height band, kept whole; returns (mesh, xy bounds).

    Keeping whole faces leaves large primitives (a box's side) intact; scanned meshes with small
    triangles are cut close to the box.
    """
    if fp is None:
        c = mesh.bounds.mean(axis=0)
        half = np.minimum(mesh.extents[:2] / 2, options.max_extent_m / 2)
        lo, hi = c[:2] - half, c[:2] + half
        zlo, zhi = -np.inf, np.inf
    else:
        lo = np.array(fp.xy_min) - options.margin_m
        hi = np.array(fp.xy_max) + options.margin_m
        zlo, zhi = fp.z_min - options.below_m, fp.z_max + options.above_m
    tri = mesh.triangles
    tmin, tmax = tri.min(axis=1), tri.max(axis=1)
    keep = np.all((tmax[:, :2] >= lo) & (tmin[:, :2] <= hi), axis=1) & (tmax[:, 2] >= zlo) & (tmin[:, 2] <= zhi)
    # a touched component that is small (a box, a rock) stays whole, so solids stay closed; a large
    # closed one (a floor slab) is cut by the crop's vertical planes and capped, keeping its thickness
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(mesh.faces))
    reach = hi - lo + 2 * options.margin_m
    cut_solids = []
    for comp in np.unique(labels[keep]):
        faces = labels == comp
        ext = tmax[faces, :2].max(axis=0) - tmin[faces, :2].min(axis=0)
        if np.all(ext <= reach):
            keep |= faces
            continue
        cut = cut_to_box(mesh.submesh([np.flatnonzero(faces)], append=True), lo, hi)
        if cut is not None:
            keep &= ~faces
            cut_solids.append(cut)
    if not keep.any() and not cut_solids:
        raise InputError(None, "crop", "no terrain faces inside the clip's footprint; check the transform")
    kept = [mesh.submesh([np.flatnonzero(keep)], append=True)] if keep.any() else []
    out = trimesh.util.concatenate(kept + [c for c in cut_solids if len(c.faces)])
    if len(out.faces) > options.max_faces:
        v, f = fast_simplification.simplify(
            out.vertices, out.faces, target_reduction=1 - options.max_faces / len(out.faces)
        )
        out = trimesh.Trimesh(v, f)
    return out, np.array([lo, hi])


def cut_to_box(solid: trimesh.Trimesh, xy_lo: np.ndarray, xy_hi: np.ndarray) -> trimesh.Trimesh | None:
    """A closed convex mesh cut to the vertical prism over [xy_lo, xy_hi] (halfspace intersection),
    or None when the mesh is not convex or the cut is empty."""

    if not solid.is_convex:
        return None
    normals = solid.face_normals
    offsets = np.einsum("fk,fk->f", normals, solid.triangles[:, 0])
    box_n = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, -1.0, 0], [0, 1.0, 0]])
    box_d = np.array([-xy_lo[0], xy_hi[0], -xy_lo[1], xy_hi[1]])
    a, d = np.vstack([normals, box_n]), np.concatenate([offsets, box_d])  # a x <= d
    # Chebyshev centre: the interior point HalfspaceIntersection needs
    norm = np.linalg.norm(a, axis=1)
    lp = linprog(np.r_[0, 0, 0, -1.0], A_ub=np.c_[a, norm], b_ub=d, bounds=[(None, None)] * 3 + [(0, None)])
    if not lp.success or lp.x[3] <= 1e-6:
        return None
    cut = HalfspaceIntersection(np.c_[a, -d], lp.x[:3])
    return trimesh.convex.convex_hull(cut.intersections)


def solidify(mesh: trimesh.Trimesh, floor_z: float) -> trimesh.Trimesh:
    """Close an open, upward-facing surface into a solid down to ``floor_z`` (walls on its boundary)."""
    if mesh.is_watertight:
        return mesh
    edges = mesh.edges  # directed, per face
    sorted_edges = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(sorted_edges, axis=0, return_inverse=True, return_counts=True)
    boundary = edges[counts[inverse.ravel()] == 1]
    n = len(mesh.vertices)
    bottom = mesh.vertices.copy()
    bottom[:, 2] = floor_z
    verts = np.vstack([mesh.vertices, bottom])
    a, b = boundary[:, 0], boundary[:, 1]
    walls = np.vstack([np.column_stack([b, a, a + n]), np.column_stack([b, a + n, b + n])])
    faces = np.vstack([mesh.faces, mesh.faces[:, ::-1] + n, walls])
    return trimesh.Trimesh(verts, faces, process=True)


def as_box(hull: trimesh.Trimesh) -> BoxGeom | None:
    if len(hull.vertices) != 8:
        return None
    obb = hull.bounding_box_oriented
    if abs(obb.volume - hull.volume) > BOX_VOLUME_TOLERANCE * hull.volume:
        return None
    tf = obb.primitive.transform
    quat = trimesh.transformations.quaternion_from_matrix(tf)  # wxyz
    return BoxGeom(tuple(tf[:3, 3]), tuple(quat), tuple(np.asarray(obb.primitive.extents) / 2))


def _inside_convex(piece: trimesh.Trimesh, pts: np.ndarray) -> np.ndarray:
    normals, origins = piece.face_normals, piece.triangles[:, 0]
    return np.all(np.einsum("fk,pfk->pf", normals, pts[:, None, :] - origins[None]) <= 1e-9, axis=1)


def fidelity_report(
    original_solid: trimesh.Trimesh, pieces: list[trimesh.Trimesh], hm: Heightmap, floor_z: float, n: int, seed: int = 0
) -> dict:
    rng = np.random.default_rng(seed)
    lo, hi = original_solid.bounds
    pts = rng.uniform(lo, hi, size=(n, 3))
    chunk = 5_000  # bounds the memory of trimesh's ray-based containment test
    # containment per connected component: solids that touch (a ramp standing on a slab) share
    # coincident faces, which break a ray-parity test on their union
    components = original_solid.split(only_watertight=False) if original_solid.body_count > 1 else [original_solid]
    inside_orig = np.zeros(n, bool)
    for comp in components:
        for i in range(0, n, chunk):
            inside_orig[i : i + chunk] |= comp.contains(pts[i : i + chunk])
    inside_union = np.zeros(n, bool)
    for p in pieces:
        for i in range(0, n, chunk):
            inside_union[i : i + chunk] |= _inside_convex(p, pts[i : i + chunk])
    union = np.logical_or(inside_orig, inside_union).sum()
    iou = float(np.logical_and(inside_orig, inside_union).sum() / union) if union else 1.0
    surf, _ = trimesh.sample.sample_surface(original_solid, 2000, seed=seed)
    dist = np.min(np.stack([np.abs(trimesh.proximity.signed_distance(p, surf)) for p in pieces]), axis=0)
    ny, nx = hm.shape
    hm_hi = hm.origin_w + hm.resolution_m * np.array([nx - 1, ny - 1])
    xy = rng.uniform(hm.origin_w, hm_hi, size=(1000, 2))  # over the cropped region the heightmap covers
    ray = top_heights(original_solid, xy, floor_z)
    hm_err = np.abs(sample_np(hm, xy) - ray)
    return {
        "volume_iou": round(iou, 4),
        "surface_deviation_mean_m": round(float(dist.mean()), 5),
        "surface_deviation_max_m": round(float(dist.max()), 5),
        "heightmap_error_p95_m": round(float(np.percentile(hm_err, 95)), 5),
        "heightmap_error_max_m": round(float(hm_err.max()), 5),
    }


def build_terrain(
    mesh: trimesh.Trimesh, footprint: Footprint | None = None, options: SceneOptions = SceneOptions(), progress=None
) -> Terrain:
    """Crop, solidify, convexify, bake the heightmap and measure fidelity. ``progress(step)`` if given."""
    step = progress or (lambda _name: None)
    t0 = time.perf_counter()
    step("crop")
    cropped, xy_bounds = crop(mesh, footprint, options.crop)
    floor_z = float(cropped.bounds[0, 2])
    solid = solidify(cropped, floor_z - 0.05)
    step("convex decomposition")
    pieces = convex_pieces(solid, options.convex)
    boxes, hulls = [], []
    for p in pieces:
        box = as_box(p) if options.boxes_as_primitives else None
        (boxes.append(box) if box is not None else hulls.append(p))
    step("heightmap")
    hm = bake(solid, xy_bounds, options.heightmap_resolution_m, floor_z)
    step("fidelity report")
    report = fidelity_report(solid, pieces, hm, floor_z, options.report_samples)
    report.update(
        {
            "pieces": len(pieces),
            "boxes": len(boxes),
            "mesh_hulls": len(hulls),
            "total_vertices": int(sum(len(p.vertices) for p in hulls) + 8 * len(boxes)),
            "input_faces": int(len(mesh.faces)),
            "cropped_faces": int(len(cropped.faces)),
            "floor_z_m": floor_z,
            "heightmap_shape": list(hm.shape),
            "heightmap_resolution_m": hm.resolution_m,
            "build_seconds": round(time.perf_counter() - t0, 3),
        }
    )
    bounds = np.array([[*xy_bounds[0], floor_z], [*xy_bounds[1], float(solid.bounds[1, 2])]])
    return Terrain(hulls, boxes, floor_z, hm, bounds, report)


# ---------------------------------------------------------------- cache and outputs


def cache_root() -> Path:
    return cache_base() / "scenes"


def cache_key(mesh_path: Path, transform: np.ndarray, footprint: Footprint | None, options: SceneOptions) -> str:
    h = hashlib.sha256()
    h.update(CACHE_VERSION.encode())
    h.update(Path(mesh_path).read_bytes())
    h.update(np.ascontiguousarray(transform, dtype=np.float64).tobytes())
    h.update(
        json.dumps(
            [None if footprint is None else asdict(footprint), asdict(options)], sort_keys=True, default=str
        ).encode()
    )
    return h.hexdigest()[:32]


def save_terrain(terrain: Terrain, out_dir: Path, extra=None) -> None:
    """hulls/*.stl, boxes.json, heightmap.npz, report.json, scene.xml (terrain MJCF) and whatever
    ``extra(directory)`` writes, into ``out_dir`` whole: built beside it, then renamed."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(out_dir, None, "is an existing file; expected a directory path")
    tmp = out_dir.with_name(f".{out_dir.name}.tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        _write_terrain(terrain, tmp, extra)
        if out_dir.exists():
            shutil.rmtree(out_dir)
        os.replace(tmp, out_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _write_terrain(terrain: Terrain, tmp: Path, extra) -> None:
    (tmp / "hulls").mkdir(parents=True)
    for i, hull in enumerate(terrain.hulls):
        hull.export(tmp / "hulls" / f"hull_{i:03d}.stl")
    write_json(tmp / "boxes.json", [asdict(b) for b in terrain.boxes])
    terrain.heightmap.save(tmp / "heightmap.npz")
    write_json(tmp / "meta.json", {"floor_z_m": terrain.floor_z_m, "bounds_w": terrain.bounds_w.tolist()})
    write_json(tmp / "report.json", terrain.report)
    (tmp / "scene.xml").write_text(terrain_mjcf(terrain))
    if extra is not None:
        extra(tmp)


def load_terrain(directory: Path) -> Terrain:
    meta = json.loads((directory / "meta.json").read_text())
    hulls = [trimesh.load(p, force="mesh") for p in sorted((directory / "hulls").glob("*.stl"))]
    boxes = [
        BoxGeom(tuple(b["center_w"]), tuple(b["quat_w"]), tuple(b["half_size_m"]))
        for b in json.loads((directory / "boxes.json").read_text())
    ]
    return Terrain(
        hulls,
        boxes,
        float(meta["floor_z_m"]),
        Heightmap.load(directory / "heightmap.npz"),
        np.array(meta["bounds_w"]),
        json.loads((directory / "report.json").read_text()),
    )


def terrain_mjcf(terrain: Terrain) -> str:
    """Stand-alone MJCF of the terrain (hull vertices inline); include it beside the G1."""

    spec = mujoco.MjSpec()
    spec.modelname = "terrain"
    spec.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], pos=[0, 0, terrain.floor_z_m]
    )
    for i, b in enumerate(terrain.boxes):
        spec.worldbody.add_geom(
            name=f"terrain_box_{i:03d}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=list(b.center_w),
            quat=list(b.quat_w),
            size=list(b.half_size_m),
        )
    for i, hull in enumerate(terrain.hulls):
        spec.add_mesh(name=f"terrain_hull_{i:03d}", uservert=np.asarray(hull.vertices, np.float64).ravel().tolist())
        spec.worldbody.add_geom(
            name=f"terrain_hull_{i:03d}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"terrain_hull_{i:03d}"
        )
    spec.compile()
    return spec.to_xml()


MIN_VOLUME_IOU = 0.9  # a convex terrain below this volume IoU with its mesh is refused


class LowFidelityError(InputError):
    """The convex terrain does not match its mesh (volume IoU below the threshold); ``terrain`` has the report."""

    def __init__(self, mesh_path: Path, terrain: Terrain, min_iou: float):
        self.terrain = terrain
        iou = terrain.report["volume_iou"]
        super().__init__(
            mesh_path,
            None,
            f"volume IoU {iou} of the convex terrain against the cropped mesh is below {min_iou} (--min-iou)",
        )


def build_cached(
    mesh_path: Path,
    transform: np.ndarray | None = None,
    footprint: Footprint | None = None,
    options: SceneOptions = SceneOptions(),
    rebuild: bool = False,
    progress=None,
    min_volume_iou: float = MIN_VOLUME_IOU,
) -> tuple[Terrain, bool, Path]:
    """(terrain, cache_hit, cache_dir). The key covers mesh bytes, transform, footprint and options.
    A terrain whose volume IoU is below ``min_volume_iou`` raises ``LowFidelityError`` (it is cached,
    so its report can be read)."""

    transform = np.eye(4) if transform is None else transform
    if not Path(mesh_path).is_file():
        raise InputError(mesh_path, None, "mesh file not found")
    key_dir = cache_root() / cache_key(mesh_path, transform, footprint, options)
    hit = key_dir.is_dir() and not rebuild
    if hit:
        terrain = load_terrain(key_dir)
    else:
        built = build_terrain(load_mesh(mesh_path, transform=transform), footprint, options, progress)
        key_dir.parent.mkdir(parents=True, exist_ok=True)
        save_terrain(built, key_dir)
        terrain = load_terrain(key_dir)  # as every later hit reads it: a cold and a warm cache give equal terrains
    if terrain.report["volume_iou"] < min_volume_iou:
        raise LowFidelityError(mesh_path, terrain, min_volume_iou)
    return terrain, hit, key_dir
