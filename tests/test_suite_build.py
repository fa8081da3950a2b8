"""`egohtr-rl suite build`: a manifest of a holosoma clip (from a local wheel of the same layout),
a plain G1 clip and a fitted terrain becomes trainable task files; bad manifests are refused."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from egohtr_rl.cli import main
from egohtr_rl.suite.build import HOLOSOMA_CLIMB
from egohtr_rl.tasks import load_task
from tests.conftest import DEMO

MANIFEST = """
[[task]]
name = "climb"
holosoma = 3

[[task]]
name = "flat"
reference = "{flat}"

[[task]]
name = "stones"
reference = "{flat}"
fit = "stones"
height_m = 0.2

[[task]]
name = "stones_window"
reference = "{flat}"
fit = "stones"
height_m = 0.2
window_s = [0.0, 4.6]
"""


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """A wheel holding sequence 3 as 2 s (240 frames at 120 fps) of the shipped demo mocap and its boxes."""
    path = tmp_path_factory.mktemp("wheel") / "holosoma_retargeting-0.1.0-py3-none-any.whl"
    prefix = HOLOSOMA_CLIMB.format(3)
    clip = path.parent / "clip.npy"
    np.save(clip, np.load(DEMO / "climb_box_up_human.npy")[:240])
    with zipfile.ZipFile(path, "w") as z:
        z.write(clip, prefix + "mocap_climb_seq_3_joint_positions_f0-240.npy")
        z.write(DEMO / "climb_boxes.obj", prefix + "multi_boxes.obj")
        z.writestr("holosoma_retargeting/__init__.py", "")
    return path


def test_suite_build_makes_every_kind_of_task_and_keeps_built_ones(tmp_path, wheel, capsys):
    manifest = tmp_path / "suite.toml"
    manifest.write_text(MANIFEST.format(flat=DEMO / "flat_cmu_01_01_g1.npz"))
    out = tmp_path / "suite"
    assert main(["suite", "build", "--manifest", str(manifest), "--out", str(out), "--wheel", str(wheel)]) == 0
    assert "4 tasks in" in capsys.readouterr().out
    climb, flat, stones = (load_task(out / f"{n}.toml") for n in ("climb", "flat", "stones"))
    assert climb.terrain_mesh == out / "data" / "climb" / "multi_boxes.obj" and climb.skeleton == "holosoma_mocap"
    assert climb.reference.is_file() and climb.motion_source.name == "mocap_climb_seq_3_joint_positions_f0-240.npy"
    assert flat.terrain_mesh is None and flat.reference == DEMO / "flat_cmu_01_01_g1.npz"
    assert stones.terrain_mesh.name == "stones.obj" and stones.terrain_scale == "real"
    from egohtr_rl.g1motion.robot_io import read_npz

    src, lifted = read_npz(DEMO / "flat_cmu_01_01_g1.npz"), read_npz(stones.reference)
    np.testing.assert_allclose(lifted.body_pos_w[:, 0, 2] - src.body_pos_w[:, 0, 2], 0.2, atol=1e-6)
    # the env's terrain puts a stone under every landing of the lifted clip (the mesh is in the clip's world)
    from egohtr_rl.envs.setup import build_parts
    from egohtr_rl.scene.fitted import footholds

    hm = build_parts(stones).heightmap
    xy = np.array([f.pos_w[:2] for f in footholds(lifted)])
    ij = np.round((xy - hm.origin_w) / hm.resolution_m).astype(int)
    np.testing.assert_allclose(hm.heights_m[ij[:, 1], ij[:, 0]], 0.2, atol=0.01)
    # an atomic window: the task tracks 4.6 s (231 frames at 50 fps) of the same lifted clip, on its stones
    from egohtr_rl.tasks import task_motion

    window = load_task(out / "stones_window.toml")
    assert window.window_s == (0.0, 4.6) and window.terrain_mesh.name == "stones.obj"
    cut = task_motion(window)
    assert cut.num_frames == 231
    np.testing.assert_allclose(cut.body_pos_w, lifted.body_pos_w[:231], atol=1e-6)
    mtime = (out / "climb.toml").stat().st_mtime_ns
    assert (
        main(
            ["suite", "build", "--manifest", str(manifest), "--out", str(out), "--wheel", str(wheel), "--only", "climb"]
        )
        == 0
    )
    assert (out / "climb.toml").stat().st_mtime_ns == mtime  # built earlier: kept


@pytest.mark.parametrize(
    "text, message",
    [
        ('[[task]]\nname = "a"\nholosoma = 0\nreference = "x.npz"\n', "expected exactly one of `holosoma`"),
        (
            '[[task]]\nname = "a"\nholosoma = 0\nfit = "stones"\n',
            "field 'task[0].fit': a fitted terrain needs a `reference` clip",
        ),
        ('[[task]]\nname = "a"\nreference = "x.npz"\nfit = "ramp"\n', "task[0].fit"),
        ('[[task]]\nname = "a"\nholosoma = 0\n[[task]]\nname = "a"\nholosoma = 1\n', "expected a new file name"),
        ("", "the manifest lists no [[task]]"),
        (
            '[[task]]\nname = "a"\nreference = "x.npz"\nwindow_s = [3.0, 1.0]\n',
            "field 'task[0].window_s': expected [start",
        ),
    ],
)
def test_bad_manifests_are_refused(tmp_path, capsys, text, message):
    manifest = tmp_path / "suite.toml"
    manifest.write_text(text)
    assert main(["suite", "build", "--manifest", str(manifest), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(manifest) in err and message in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_unknown_only_name_and_bad_wheel(tmp_path, capsys):
    manifest = tmp_path / "suite.toml"
    manifest.write_text('[[task]]\nname = "a"\nholosoma = 0\n')
    assert main(["suite", "build", "--manifest", str(manifest), "--out", str(tmp_path / "o"), "--only", "b"]) == 2
    assert "--only': no task named b (known: a)" in capsys.readouterr().err
    bad = tmp_path / "holosoma_retargeting-0.1.0-py3-none-any.whl"
    bad.write_text("not a zip")
    assert main(["suite", "build", "--manifest", str(manifest), "--out", str(tmp_path / "o"), "--wheel", str(bad)]) == 2
    assert "not a wheel (zip) file" in capsys.readouterr().err
    assert not (tmp_path / "o" / "a.toml").exists()


def test_the_manifest_is_not_a_task_file(capsys):
    from tests.conftest import REPO

    assert main(["train", str(REPO / "tasks" / "suite.toml"), "--smoke"]) == 2
    assert (
        "this is a suite manifest, not a task file: `egohtr-rl suite build` makes its task files"
        in capsys.readouterr().err
    )
