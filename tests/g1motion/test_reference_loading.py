"""Task references in any G1 layout (converted on first use, cached by content), `convert --transform`,
and the metrics warning for a G1 npz without a terrain transform."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from egohtr_rl.cli import main
from egohtr_rl.g1motion import reference as ref_mod
from egohtr_rl.g1motion.reference import converted_path, load_reference
from egohtr_rl.g1motion.robot_io import read_npz, write_lafan_csv, write_npz
from egohtr_rl.tasks import load_task

DEMO = Path(__file__).resolve().parents[2] / "assets" / "demo"


@pytest.fixture()
def flat_csv(tmp_path, monkeypatch):
    monkeypatch.setenv("EGOHTR_RL_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "walk.csv"
    write_lafan_csv(path, read_npz(DEMO / "flat_cmu_01_01_g1.npz"))
    return path


def test_a_task_may_name_a_lafan_csv_and_it_is_converted_once(tmp_path, flat_csv, monkeypatch, capsys):
    task_path = tmp_path / "walk.toml"
    task_path.write_text(f'name = "walk"\n[motion]\nreference = "{flat_csv.name}"\n')
    task = load_task(task_path)
    motion = load_reference(task.reference, task.terrain_mesh)
    source_frames = read_npz(DEMO / "flat_cmu_01_01_g1.npz").num_frames
    assert motion.fps == 50.0 and abs(motion.num_frames - round(source_frames * 50 / 30)) <= 1  # LAFAN1: 30 fps
    assert motion.contact.any(axis=0).all()  # derived from the feet, not all-false
    assert converted_path(flat_csv, None).is_file()
    monkeypatch.setattr(ref_mod, "convert_g1_motion", lambda *a, **k: pytest.fail("converted again"))
    again = load_reference(task.reference, task.terrain_mesh)
    np.testing.assert_array_equal(again.joint_pos, motion.joint_pos.astype(np.float32))
    assert capsys.readouterr().err == ""  # no terrain: nothing to warn about
    # an edited file gets a new cache key: it will be converted again
    old = converted_path(flat_csv, None)
    rows = flat_csv.read_text().splitlines()
    flat_csv.write_text("\n".join(rows + rows[-1:]) + "\n")
    assert converted_path(flat_csv, None) != old and not converted_path(flat_csv, None).is_file()


def test_a_peer_reference_with_a_terrain_mesh_warns_that_the_identity_is_assumed(flat_csv, capsys):
    load_reference(flat_csv, DEMO / "climb_boxes.obj")
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "identity is assumed" in err and "climb_boxes.obj" in err


def test_own_npz_reference_is_read_as_is(tmp_path, capsys):
    motion = load_reference(DEMO / "climb_box_up_g1.npz", DEMO / "climb_boxes.obj")
    assert not np.array_equal(motion.terrain_transform_w, np.eye(4)) and capsys.readouterr().err == ""
    # one of this project's npz files without its transform, on a mesh: warned, identity used
    stripped = tmp_path / "stripped.npz"
    np.savez(stripped, **{k: v for k, v in np.load(DEMO / "climb_box_up_g1.npz").items() if k != "terrain_transform_w"})
    assert np.array_equal(load_reference(stripped, DEMO / "climb_boxes.obj").terrain_transform_w, np.eye(4))
    assert "identity is assumed" in capsys.readouterr().err


def test_convert_transform_is_written_and_silences_the_warning(tmp_path, flat_csv, capsys):
    t = np.eye(4)
    t[:3, 3] = [0.5, -1.0, 0.02]
    np.save(tmp_path / "t.npy", t)
    out = tmp_path / "walk.npz"
    args = [
        "convert",
        str(flat_csv),
        "--out",
        str(out),
        "--terrain",
        str(DEMO / "climb_boxes.obj"),
        "--transform",
        str(tmp_path / "t.npy"),
    ]
    assert main(args) == 0
    assert "warning" not in capsys.readouterr().err
    np.testing.assert_allclose(read_npz(out).terrain_transform_w, t)


def test_metrics_warns_for_a_g1_npz_without_a_transform(tmp_path, capsys):
    demo = read_npz(DEMO / "climb_box_up_g1.npz")
    with_t = tmp_path / "with.npz"
    write_npz(with_t, demo)
    without = tmp_path / "without.npz"
    np.savez(without, **{k: v for k, v in np.load(with_t).items() if k != "terrain_transform_w"})
    human = DEMO / "climb_box_up_human.npy"
    assert main(["metrics", str(with_t), str(human), "--skeleton", "holosoma_mocap"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert main(["metrics", str(without), str(human), "--skeleton", "holosoma_mocap"]) == 0
    err = capsys.readouterr().err
    assert "no terrain_transform_w" in err and str(without) in err


def count_opens(monkeypatch, path: Path) -> list:
    """Every open() of ``path`` from now on (builtins and pathlib both go through io.open)."""
    import builtins
    import io

    opened, real = [], io.open

    def counting(file, *args, **kwargs):
        if isinstance(file, (str, Path)) and Path(file).resolve() == path.resolve():
            opened.append(file)
        return real(file, *args, **kwargs)

    monkeypatch.setattr(io, "open", counting)
    monkeypatch.setattr(builtins, "open", counting)
    return opened


def test_a_reference_file_is_read_once(tmp_path, flat_csv, monkeypatch):
    own = tmp_path / "own.npz"
    own.write_bytes((DEMO / "flat_cmu_01_01_g1.npz").read_bytes())
    opened = count_opens(monkeypatch, own)
    load_reference(own)
    assert len(opened) == 1
    opened_csv = count_opens(monkeypatch, flat_csv)
    load_reference(flat_csv)  # converted and cached: still one read of the source
    assert len(opened_csv) == 1


class _RunsCode:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        import os

        return (os.system, (f"touch {self.marker}",))


def test_a_gmr_pickle_that_would_run_code_is_refused(tmp_path, capsys):
    import pickle

    marker = tmp_path / "ran"
    evil = tmp_path / "evil.pkl"
    evil.write_bytes(pickle.dumps({"fps": 30.0, "root_pos": _RunsCode(marker)}))
    assert main(["convert", str(evil), "--out", str(tmp_path / "out.npz")]) == 2
    err = capsys.readouterr().err
    assert "refusing to load" in err and "system" in err and str(evil) in err and "Traceback" not in err
    assert not marker.exists() and not (tmp_path / "out.npz").exists()
