"""Skeleton maps are found by shipped name (either spelling), by name in the current directory, or by path."""

from __future__ import annotations

from egohtr_rl.motion.skeleton_map import load_skeleton_map, resolve_map_path
from tests.conftest import REPO

SHIPPED = REPO / "egohtr_rl" / "skeletons" / "holosoma_mocap.toml"


def test_hyphenated_shipped_name():
    assert resolve_map_path("holosoma-mocap") == resolve_map_path("holosoma_mocap")
    assert load_skeleton_map("holosoma-mocap").name == "holosoma_mocap"


def test_map_in_the_current_directory_by_name(tmp_path, monkeypatch):
    (tmp_path / "mine.toml").write_text(SHIPPED.read_text().replace('name = "holosoma_mocap"', 'name = "mine"'))
    monkeypatch.chdir(tmp_path)
    m = load_skeleton_map("mine")
    assert m.name == "mine" and len(m.source.joint_names) == 53
