"""A thin ground slab much larger than the crop, with a ramp on it (issue: the crop used to keep the
slab's top and bottom faces and extrude both, volume IoU 0.06): the slab is cut to the crop and keeps
its thickness; a terrain below the IoU threshold is refused with its report written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from egohtr_rl.cli import main
from egohtr_rl.scene.build import Footprint, build_terrain
from egohtr_rl.scene.procedural import slab_and_ramp

SLAB_M = 0.04
CRAWL = Footprint(xy_min=(-1.0, -0.4), xy_max=(4.0, 0.4), z_min=0.0, z_max=0.45)  # low root, along the ramp


def test_cut_slab_keeps_its_thickness_and_the_build_matches_the_mesh():
    terrain = build_terrain(slab_and_ramp(slab_thickness_m=SLAB_M), CRAWL)
    assert terrain.report["volume_iou"] >= 0.95, terrain.report
    slab = [
        b
        for b in terrain.boxes
        if np.isclose(2 * b.half_size_m[2], SLAB_M, atol=1e-6) or np.isclose(2 * min(b.half_size_m), SLAB_M, atol=1e-6)
    ]
    assert len(slab) == 1
    lo, hi = terrain.bounds_w[0, :2], terrain.bounds_w[1, :2]
    half = np.asarray(slab[0].half_size_m)
    np.testing.assert_allclose(sorted(2 * half), sorted([SLAB_M, *(hi - lo)]), atol=1e-6)  # crop-sized, 4 cm thick
    assert slab[0].center_w[2] == pytest.approx(-SLAB_M / 2, abs=1e-6)  # nothing below the slab
    assert terrain.floor_z_m == pytest.approx(-SLAB_M, abs=1e-6)


def test_a_terrain_below_the_iou_threshold_exits_2_with_its_report(tmp_path, monkeypatch, capsys):
    import trimesh

    monkeypatch.setenv("EGOHTR_RL_CACHE", str(tmp_path / "cache"))
    mesh = tmp_path / "ring.stl"  # a ring lying on the floor: one convex hull of it fills its hole
    trimesh.creation.torus(major_radius=0.5, minor_radius=0.15).apply_translation([0, 0, 0.15]).export(mesh)
    out = tmp_path / "scene"
    assert main(["scene", str(mesh), "--out", str(out), "--max-hulls", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "volume IoU" in err and "below 0.9" in err and str(out / "report.json") in err
    assert [p.name for p in out.iterdir()] == ["report.json"]
    assert 0.1 < json.loads((out / "report.json").read_text())["volume_iou"] < 0.9
    # the same build with a lower threshold is accepted (from the cache)
    assert main(["scene", str(mesh), "--out", str(tmp_path / "ok"), "--max-hulls", "1", "--min-iou", "0.1"]) == 0
