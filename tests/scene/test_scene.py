"""Terrain: loading and repair, transform and crop, convex pieces, heightmap and sampler, cache."""

from __future__ import annotations

import warnings

import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

from egohtr_rl.errors import InputError
from egohtr_rl.scene import procedural
from egohtr_rl.scene.build import CropOptions, Footprint, SceneOptions, build_cached, build_terrain, crop
from egohtr_rl.scene.heightmap import bake, sample_np
from egohtr_rl.scene.heights import top_heights
from egohtr_rl.scene.mesh import load_mesh
from egohtr_rl.scene.scan import ScanPattern, height_scan, sample_bilinear

FAST = SceneOptions(report_samples=20_000)


def test_sampler_matches_ray_casts_on_a_tilted_plane():
    """Bilinear interpolation is exact on a plane: heightmap samples equal direct ray casts."""
    plane = trimesh.creation.box(extents=[4, 4, 0.1])
    plane.apply_transform(trimesh.transformations.rotation_matrix(0.2, [1, 0.3, 0]))
    hm = bake(plane, np.array([[-1.5, -1.5], [1.5, 1.5]]), 0.05, floor_z_m=None)
    xy = np.random.default_rng(0).uniform(-1.4, 1.4, size=(500, 2))
    direct = top_heights(plane, xy, floor_z=None)
    np.testing.assert_allclose(sample_np(hm, xy), direct, atol=1e-6)
    jax_h = sample_bilinear(jnp.asarray(hm.heights_m), jnp.asarray(hm.origin_w), hm.resolution_m, jnp.asarray(xy))
    np.testing.assert_allclose(np.asarray(jax_h), direct, atol=1e-4)  # float32


def test_height_scan_is_yaw_aligned():
    hm_heights = jnp.asarray(np.tile(np.arange(101) * 0.01, (101, 1)))  # height = 0.01 * ix: slope along +x
    origin = jnp.asarray([-0.5, -0.5])
    pattern = ScanPattern(size_m=(0.2, 0.0), spacing_m=0.1)  # three points along the heading
    offsets = jnp.asarray(pattern.offsets_b())
    pos = jnp.asarray([0.0, 0.0, 1.0])
    ahead = height_scan(hm_heights, origin, 0.01, pos, jnp.asarray(0.0), offsets)
    np.testing.assert_allclose(np.asarray(ahead), 1.0 - np.array([0.4, 0.5, 0.6]), atol=1e-5)
    turned = height_scan(hm_heights, origin, 0.01, pos, jnp.asarray(np.pi), offsets)  # facing -x: reversed
    np.testing.assert_allclose(np.asarray(turned), 1.0 - np.array([0.6, 0.5, 0.4]), atol=1e-5)


def test_transform_and_crop(tmp_path, demo_boxes_path):
    t = np.eye(4)
    t[:3, :3] *= 0.5
    t[:3, 3] = [10.0, 0.0, 0.0]
    mesh = load_mesh(demo_boxes_path, transform=t)
    raw = load_mesh(demo_boxes_path)
    np.testing.assert_allclose(mesh.bounds, raw.bounds * 0.5 + [10, 0, 0], atol=1e-9)
    far = trimesh.util.concatenate(
        [
            raw,
            trimesh.creation.box(extents=[1, 1, 1], transform=trimesh.transformations.translation_matrix([30, 0, 0.5])),
        ]
    )
    fp = Footprint((-1.0, -1.0), (0.5, 0.5), 0.0, 1.5)
    cropped, bounds = crop(far, fp, CropOptions(margin_m=0.5))
    assert cropped.bounds[1, 0] < 5.0  # the far box is gone
    assert len(cropped.split()) == 3 and all(c.is_watertight for c in cropped.split())  # boxes stay whole
    np.testing.assert_allclose(bounds, [[-1.5, -1.5], [1.0, 1.0]])


@pytest.mark.parametrize("name", ["boxes", "stepping_stones", "beam"])
def test_fidelity_targets(name, demo_boxes_path):
    mesh = {
        "boxes": lambda: load_mesh(demo_boxes_path),
        "stepping_stones": procedural.stepping_stones,
        "beam": procedural.beam,
    }[name]()
    r = build_terrain(mesh, None, FAST).report
    assert r["pieces"] <= 32 and r["volume_iou"] >= 0.95
    assert r["surface_deviation_max_m"] <= 0.02 and r["heightmap_error_p95_m"] <= 0.01


def test_non_convex_piece_goes_through_coacd():
    """A U-shaped solid (one component, far from convex) is split by coacd within the budget."""
    from egohtr_rl.scene.convex import ConvexOptions, convex_pieces, is_convex_piece

    parts = [
        trimesh.creation.box(
            extents=[1.0, 0.2, 0.3], transform=trimesh.transformations.translation_matrix([0, -0.4, 0])
        ),
        trimesh.creation.box(
            extents=[1.0, 0.2, 0.3], transform=trimesh.transformations.translation_matrix([0, 0.4, 0])
        ),
        trimesh.creation.box(
            extents=[0.2, 1.0, 0.3], transform=trimesh.transformations.translation_matrix([-0.4, 0, 0])
        ),
    ]
    u_shape = trimesh.boolean.union(parts, engine="manifold")
    assert len(u_shape.split()) == 1 and not is_convex_piece(u_shape)
    pieces = convex_pieces(u_shape, ConvexOptions(max_hulls=8))
    assert 2 <= len(pieces) <= 8 and all(len(p.vertices) <= 64 for p in pieces)
    assert sum(p.volume for p in pieces) == pytest.approx(u_shape.volume, rel=0.1)


def test_cache_hit_miss_and_rebuild(tmp_path, monkeypatch, demo_boxes_path):
    monkeypatch.setenv("EGOHTR_RL_CACHE", str(tmp_path / "cache"))
    built, hit, key_dir = build_cached(demo_boxes_path, options=FAST)
    assert not hit and (key_dir / "heightmap.npz").is_file() and (key_dir / "scene.xml").is_file()
    terrain, hit, again = build_cached(demo_boxes_path, options=FAST)
    assert hit and again == key_dir and len(terrain.boxes) == 3
    # a cold cache gives the terrain a warm one reads, to the bit
    np.testing.assert_array_equal(built.heightmap.heights_m, terrain.heightmap.heights_m)
    _, hit, _ = build_cached(demo_boxes_path, options=FAST, rebuild=True)
    assert not hit
    _, hit, other = build_cached(
        demo_boxes_path, options=SceneOptions(report_samples=20_000, heightmap_resolution_m=0.05)
    )
    assert not hit and other != key_dir


def test_bad_meshes(tmp_path):
    (tmp_path / "empty.obj").write_text("# nothing\n")
    with pytest.raises(InputError, match="empty"):
        load_mesh(tmp_path / "empty.obj")
    with pytest.raises(InputError, match="unsupported"):
        load_mesh(tmp_path / "x.fbx")
    with pytest.raises(InputError, match="not found"):
        load_mesh(tmp_path / "missing.obj")
    box = trimesh.creation.box()
    lines = [f"v {x} {y} {z}" for x, y, z in box.vertices] + ["v nan 0 0"]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in box.faces] + ["f 1 2 9", "f 1 1 2"]
    (tmp_path / "broken.obj").write_text("\n".join(lines) + "\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mesh = load_mesh(tmp_path / "broken.obj")
    assert len(mesh.faces) == 12 and np.isfinite(mesh.vertices).all()
    assert any("non-finite" in str(w.message) or "degenerate" in str(w.message) for w in caught)
    with pytest.raises(InputError, match="4x4"):
        load_mesh(tmp_path / "broken.obj", transform=np.eye(3))


def test_scene_cli_writes_every_output(tmp_path, monkeypatch, demo_boxes_path):
    import json

    from egohtr_rl.cli import main

    monkeypatch.setenv("EGOHTR_RL_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "scene"
    motion = demo_boxes_path.parent / "climb_box_up_g1.npz"
    assert main(["scene", str(demo_boxes_path), "--motion", str(motion), "--out", str(out)]) == 0
    for name in ("scene.xml", "heightmap.npz", "report.json", "preview.png"):
        assert (out / name).is_file()
    with np.load(out / "heightmap.npz") as hm:
        assert set(hm.files) >= {"heights_m", "origin_w", "resolution_m"} and hm["heights_m"].ndim == 2
    assert json.loads((out / "report.json").read_text())["boxes"] == 3
    assert main(["scene", str(tmp_path / "nope.obj"), "--out", str(out)]) == 2
