"""`egohtr-rl task new`: from a human motion (retargeted on its terrain) and from a G1 LAFAN1 CSV
(converted) to a task file that loads and trains; refusals leave nothing behind."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from egohtr_rl.cli import main
from egohtr_rl.g1motion.robot_io import read_npz, write_lafan_csv
from egohtr_rl.tasks import load_task
from egohtr_rl.train.metrics_file import read_metrics
from tests.conftest import DEMO


@pytest.fixture()
def walk_csv(tmp_path):
    path = tmp_path / "walk.csv"
    write_lafan_csv(path, read_npz(DEMO / "flat_cmu_01_01_g1.npz"))
    return path


def new_climb_task(tmp_path) -> Path:
    """`task new` from the shipped human climb and its boxes; the task file's path."""
    out = tmp_path / "tasks" / "climb.toml"
    motion, terrain = str(DEMO / "climb_box_up_human.npy"), str(DEMO / "climb_boxes.obj")
    assert main(["task", "new", "climb", "--motion", motion, "--terrain", terrain, "--out", str(out)]) == 0
    return out


def test_human_input_gives_the_shipped_demo_task(tmp_path, capsys):
    out = new_climb_task(tmp_path)
    printed = capsys.readouterr().out
    assert "valid start frames 600/601" in printed and f"python train.py --task {out}" in printed
    task = load_task(out)
    assert task.terrain_mesh.samefile(DEMO / "climb_boxes.obj") and task.skeleton == "holosoma_mocap"
    # the same retarget as the shipped demo reference, whose task passes the smoke training (test_train_smoke)
    made, shipped = read_npz(task.reference), read_npz(DEMO / "climb_box_up_g1.npz")
    np.testing.assert_allclose(made.joint_pos, shipped.joint_pos, atol=1e-6)
    np.testing.assert_allclose(made.terrain_transform_w, shipped.terrain_transform_w, atol=1e-9)
    assert (tmp_path / "tasks" / "climb_g1.report.json").is_file()


@pytest.mark.slow(suite_s=60)
def test_the_task_made_from_human_input_passes_the_smoke_training(tmp_path, capsys):
    out = new_climb_task(tmp_path)
    run = tmp_path / "run"
    assert main(["train", str(out), "--smoke", "--out", str(run)]) == 0
    assert int(read_metrics(run)[-1]["env_steps"]) == 2048 and (run / "eval_bins.csv").is_file()


def test_existing_files_and_bad_names_are_refused_and_nothing_is_written(tmp_path, walk_csv, capsys):
    out = tmp_path / "t" / "walk.toml"
    out.parent.mkdir()
    (out.parent / "walk_g1.npz").write_bytes(b"mine")
    assert main(["task", "new", "walk", "--motion", str(walk_csv), "--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert sorted(p.name for p in out.parent.iterdir()) == ["walk_g1.npz"]
    assert main(["task", "new", "a b", "--motion", str(walk_csv), "--out", str(out)]) == 2
    assert "NAME" in capsys.readouterr().err and not out.exists()


@pytest.mark.slow(suite_s=60)
def test_a_converted_g1_csv_task_passes_the_smoke_training(tmp_path, walk_csv, capsys):
    out = tmp_path / "tasks" / "walk.toml"
    assert main(["task", "new", "walk", "--motion", str(walk_csv), "--out", str(out)]) == 0
    assert "LAFAN1-G1 CSV" in capsys.readouterr().out
    run = tmp_path / "run"
    assert main(["train", str(out), "--smoke", "--out", str(run)]) == 0
    rows = read_metrics(run)
    assert rows and int(rows[-1]["env_steps"]) == 2048 and (run / "eval.json").is_file()
