"""Task files: defaults and errors that name the file and the field."""

from __future__ import annotations

import pytest

from egohtr_rl.errors import InputError
from egohtr_rl.tasks import load_task
from tests.conftest import REPO


def write_task(tmp_path, terrain_lines: str):
    path = tmp_path / "tasks" / "t.toml"
    path.parent.mkdir()
    path.write_text(f'[motion]\nreference = "r.npz"\n[terrain]\nmesh = "m.obj"\n{terrain_lines}\n')
    return path


def test_demo_task_prunes_pairs_beyond_half_a_metre_by_default():
    assert load_task(REPO / "tasks/climb_box_up.toml").pair_margin_m == 0.5


@pytest.mark.parametrize("value", ["-0.1", '"far"', "true"])
def test_bad_pair_margin_names_file_and_field(tmp_path, value):
    path = write_task(tmp_path, f"pair_margin_m = {value}")
    with pytest.raises(InputError) as err:
        load_task(path)
    assert str(path) in str(err.value) and "terrain.pair_margin_m" in str(err.value) and "metres" in str(err.value)


def test_zero_pair_margin_keeps_every_pair(tmp_path):
    import dataclasses

    from egohtr_rl.envs.setup import build_parts
    from egohtr_rl.robot.g1 import TRAIN_CONTACT_GEOMS

    assert load_task(write_task(tmp_path, "pair_margin_m = 0")).pair_margin_m == 0.0
    demo = dataclasses.replace(load_task(REPO / "tasks/climb_box_up.toml"), pair_margin_m=0.0)
    # floor + three boxes, each paired with every training contact geom: nothing dropped
    assert build_parts(demo).model.npair == 4 * len(TRAIN_CONTACT_GEOMS)


def test_paths_resolve_against_the_task_files_own_directory(tmp_path):
    path = tmp_path / "elsewhere" / "t.toml"
    path.parent.mkdir()
    path.write_text('[motion]\nreference = "clips/r.npz"\n[terrain]\nmesh = "../m.obj"\n')
    task = load_task(path)
    assert task.reference == (tmp_path / "elsewhere" / "clips" / "r.npz").resolve()
    assert task.terrain_mesh == (tmp_path / "m.obj").resolve()
