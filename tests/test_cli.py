"""The egohtr-rl command: exit status 2 with a one-line message for user mistakes, nothing written."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from egohtr_rl.cli import main
from tests.conftest import REPO, cli, write_bvh


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(cli(*args), capture_output=True, text=True)


@pytest.mark.parametrize(
    ("make_input", "extra", "needle"),
    [
        (lambda p: p.write_text("not a bvh"), ".bvh", "not a BVH"),
        (lambda p: np.save(p, np.zeros((5, 53, 2))), ".npy", "expected shape"),
        (lambda p: None, ".npy", "file not found"),
        (lambda p: np.savez(p, foo=np.zeros(3)), ".npz", "unknown npz contents"),
        (lambda p: p.write_text("x"), ".txt", "unsupported input"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, make_input, extra, needle):
    src = tmp_path / f"in{extra}"
    make_input(src)
    out = tmp_path / "out.npz"
    proc = run_cli("retarget", str(src), "--out", str(out), "--skeleton", "holosoma_mocap")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr
    assert not out.exists() and not list(tmp_path.glob("*.report.json"))


def test_unknown_joint_names_for_the_map(tmp_path):
    hier = (
        "ROOT Root\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n End Site\n {\n  OFFSET 0 170 0\n }\n}"
    )
    src = write_bvh(tmp_path / "x.bvh", hier, np.zeros((3, 3)))
    assert main(["retarget", str(src), "--out", str(tmp_path / "o.npz"), "--skeleton", "cmu_bvh", "--unit", "cm"]) == 2


def test_retarget_writes_motion_report_and_csv(tmp_path, demo_human_path, demo_boxes_path):
    clip = tmp_path / "clip.npy"
    np.save(clip, np.load(demo_human_path)[:241])  # 2 s
    out = tmp_path / "g1.npz"
    rc = main(
        [
            "retarget",
            str(clip),
            "--out",
            str(out),
            "--terrain",
            str(demo_boxes_path),
            "--csv",
            str(tmp_path / "g1.csv"),
            "--quiet",
        ]
    )
    assert rc == 0
    report = json.loads((tmp_path / "g1.report.json").read_text())
    assert report["skeleton"] == "holosoma_mocap"  # detected from the 53-joint array
    assert report["output_frames"] == 101 and report["terrain_hulls"] == 3
    with np.load(out) as data:
        assert data["joint_pos"].shape == (101, 29) and "pelvis" in data["body_names"].tolist()
    assert np.loadtxt(tmp_path / "g1.csv", delimiter=",").shape == (101, 36)


def test_train_py_forwards_train_options(tmp_path):
    cmd = [sys.executable, str(REPO / "train.py"), "--out", str(tmp_path / "run"), "--time-budget-min", "-1"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1] == (
        "egohtr-rl train: error: argument --time-budget-min: expected a number >= 0 (minutes), got '-1' (see "
        "egohtr-rl train --help)"
    )
    assert "Traceback" not in done.stderr and not (tmp_path / "run").exists()


def test_help_shows_a_default_only_where_there_is_one_to_show():
    from egohtr_rl.cli.args import Parser

    p = Parser(prog="tool")
    p.add_argument("--seeds", type=int, default=5, help="seeds per arm")
    p.add_argument("--start", type=int, default=0, help="first frame")  # 0 == False, and still a default
    p.add_argument("--out", default=None, help="the folder")
    p.add_argument("--smoke", action="store_true", help="tiny runs")
    p.add_argument("--set", action="append", default=[], help="an override")
    p.add_argument("--root", default=None, help="the stores (default: docs/results)")
    text = " ".join(p.format_help().split())
    assert "seeds per arm (default: 5)" in text and "first frame (default: 0)" in text
    assert "(default: None)" not in text and "(default: False)" not in text and "(default: [])" not in text
    assert "the stores (default: docs/results)" in text and text.count("default") == 3
