from pathlib import Path

import numpy as np

from egohtr_rl.cli import main
from egohtr_rl.g1motion.robot_io import read_npz, write_lafan_csv

DEMO = Path(__file__).resolve().parents[2] / "assets" / "demo"


def test_convert_csv_with_terrain_warns_identity_and_derives_contacts(tmp_path, capsys):
    demo = read_npz(DEMO / "climb_box_up_g1.npz")
    write_lafan_csv(tmp_path / "clip.csv", demo)
    out = tmp_path / "clip.npz"
    assert (
        main(
            [
                "convert",
                str(tmp_path / "clip.csv"),
                "--out",
                str(out),
                "--fps",
                "50",
                "--terrain",
                str(DEMO / "climb_boxes.obj"),
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and "identity is assumed" in captured.err
    assert "LAFAN1-G1 CSV" in captured.out and "derived from the feet" in captured.out
    motion = read_npz(out)
    assert motion.fps == 50.0 and np.array_equal(motion.terrain_transform_w, np.eye(4))
    assert motion.contact.any(axis=0).all()


def test_convert_own_npz_with_its_terrain_does_not_warn(tmp_path, capsys):
    out = tmp_path / "clip.npz"
    assert (
        main(
            [
                "convert",
                str(DEMO / "climb_box_up_g1.npz"),
                "--out",
                str(out),
                "--terrain",
                str(DEMO / "climb_boxes.obj"),
            ]
        )
        == 0
    )
    assert capsys.readouterr().err == ""
    assert out.is_file()


def test_convert_bad_inputs_exit_2_with_one_line(tmp_path, capsys):
    (tmp_path / "junk.csv").write_text("a,b,c\n")
    cases = [
        ["convert", str(tmp_path / "junk.csv"), "--out", str(tmp_path / "o.npz")],
        ["convert", str(DEMO / "climb_box_up_human.npy"), "--out", str(tmp_path / "o.npz")],
        ["convert", str(DEMO / "climb_box_up_g1.npz"), "--out", str(tmp_path / "o.csv")],
        ["convert", str(tmp_path / "missing.pkl"), "--out", str(tmp_path / "o.npz")],
        ["convert", str(DEMO / "climb_box_up_g1.npz"), "--out", str(tmp_path / "o.npz"), "--fps", "0"],
    ]
    for argv in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 or err.startswith("usage:"), err
    assert not (tmp_path / "o.npz").exists()
