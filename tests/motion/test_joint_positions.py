"""Joint-position arrays with a skeleton map: the holosoma mocap layout and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from egohtr_rl.errors import InputError
from egohtr_rl.motion.joint_positions import load_joint_positions
from egohtr_rl.motion.skeleton_map import load_skeleton_map, shipped_maps


@pytest.fixture(scope="module")
def smap():
    return load_skeleton_map("holosoma_mocap")


def test_demo_clip_loads_with_map_fps_and_names(smap, demo_human_path):
    m = load_joint_positions(demo_human_path, smap)
    raw = np.load(demo_human_path)
    assert m.fps == 120.0 and len(m.joint_names) == 53 and m.joint_names[0] == "Hips"
    np.testing.assert_allclose(m.pos_w, raw, atol=1e-6)


def test_centimetre_array_is_detected_and_converted(smap, demo_human_path, tmp_path):
    np.save(tmp_path / "cm.npy", np.load(demo_human_path)[:50] * 100.0)
    with pytest.raises(InputError, match="implausible"):  # the map states metres
        load_joint_positions(tmp_path / "cm.npy", smap)
    m = load_joint_positions(tmp_path / "cm.npy", smap, unit="cm")
    np.testing.assert_allclose(m.pos_w, np.load(demo_human_path)[:50], atol=1e-5)
    text = open(smap.path).read().replace('unit = "m"', 'unit = "auto"')
    (tmp_path / "auto.toml").write_text(text)
    m = load_joint_positions(tmp_path / "cm.npy", load_skeleton_map(str(tmp_path / "auto.toml")))
    np.testing.assert_allclose(m.pos_w, np.load(demo_human_path)[:50], atol=1e-5)


def test_nan_frames_reported_by_index_or_interpolated(smap, demo_human_path, tmp_path):
    pos = np.load(demo_human_path)[:20].astype(np.float64)
    pos[7, 3, 1] = np.nan
    pos[11, 0, :] = np.inf
    np.save(tmp_path / "nan.npy", pos)
    with pytest.raises(InputError) as err:
        load_joint_positions(tmp_path / "nan.npy", smap)
    assert "[7, 11]" in str(err.value) and "nan.npy" in str(err.value)
    m = load_joint_positions(tmp_path / "nan.npy", smap, fill_nan=True)
    np.testing.assert_allclose(m.pos_w[7, 3, 1], 0.5 * (pos[6, 3, 1] + pos[8, 3, 1]))


@pytest.mark.parametrize(
    ("array", "kwargs", "needle"),
    [
        (np.zeros((10, 52, 3)), {}, "expected shape (T>=2, 53, 3)"),
        (np.zeros((10, 53)), {}, "expected shape"),
        (None, {"unit": "mm"}, "implausible"),
    ],
)
def test_bad_arrays(smap, demo_human_path, tmp_path, array, kwargs, needle):
    array = np.load(demo_human_path)[:10] if array is None else array
    np.save(tmp_path / "bad.npy", array)
    with pytest.raises(InputError) as err:
        load_joint_positions(tmp_path / "bad.npy", smap, **kwargs)
    assert needle in str(err.value)


def test_missing_fps_is_an_error(demo_human_path, tmp_path):
    text = open(load_skeleton_map("holosoma_mocap").path).read().replace("fps = 120.0\n", "")
    (tmp_path / "nofps.toml").write_text(text)
    with pytest.raises(InputError, match="pass --fps"):
        load_joint_positions(demo_human_path, load_skeleton_map(str(tmp_path / "nofps.toml")))


def test_every_shipped_map_parses_and_names_g1_bodies():
    from egohtr_rl.motion.skeleton_map import validate_robot_bodies
    from egohtr_rl.robot import g1

    assert set(shipped_maps()) >= {"holosoma_mocap", "cmu_bvh", "lafan1_bvh", "smplx"}
    for name in shipped_maps():
        validate_robot_bodies(load_skeleton_map(name), g1.body_names())


def test_unknown_map_and_bad_map_fields(tmp_path):
    with pytest.raises(InputError, match="shipped maps"):
        load_skeleton_map("no_such_skeleton")
    (tmp_path / "m.toml").write_text('[landmarks]\nroot = "Hips"\n')
    with pytest.raises(InputError, match="landmarks"):
        load_skeleton_map(str(tmp_path / "m.toml"))
