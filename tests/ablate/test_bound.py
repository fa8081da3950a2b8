"""`egohtr-rl ablate bound`: a robot that tracks the clean clip exactly, scored against noisy clips by the
env's terminations: known offsets give known failing frames, and the CLI's clips are the sweep's."""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path

import numpy as np

from egohtr_rl.ablate.bound import episodes_clear, failing_frames
from egohtr_rl.ablate.sweeps import noise_seed
from egohtr_rl.envs.config import TerminationConfig
from egohtr_rl.g1motion.reference import load_reference
from egohtr_rl.motion.noise import iid_offsets
from egohtr_rl.tasks import load_task

ROOT = Path(__file__).resolve().parents[2]
FLAT = ROOT / "tasks/flat_cmu_01_01.toml"


def test_an_episode_reaches_the_end_only_past_every_failing_frame():
    fails = np.array([True, False, False, True, False])  # frame 0 is never scored: a step scores where it lands
    assert episodes_clear(fails).tolist() == [False, False, False, True]
    assert episodes_clear(np.zeros(4, bool)).all()


def test_height_offsets_past_the_thresholds_fail_and_the_others_do_not():
    task = load_task(FLAT)
    clean = load_reference(task.reference, task.terrain_mesh)
    dz = np.zeros(clean.num_frames)
    dz[[50, 80, 120]] = [0.3, 0.2, -0.26]  # every body moves together, as root noise moves them
    noisy = replace(clean, body_pos_w=clean.body_pos_w + np.array([0.0, 0.0, 1.0]) * dz[:, None, None])
    fails = failing_frames(clean, noisy, TerminationConfig())
    assert np.flatnonzero(fails).tolist() == [50, 120]
    # only the end-effector check on: the same frames; every height check off: none
    assert np.flatnonzero(failing_frames(clean, noisy, TerminationConfig(anchor_height_m=0.0))).tolist() == [50, 120]
    off = TerminationConfig(anchor_height_m=0.0, end_effector_height_m=0.0)
    assert not failing_frames(clean, noisy, off).any()
    # a sideways offset trips only the foothold check, when it is on
    side = replace(clean, body_pos_w=clean.body_pos_w + np.array([0.3, 0.0, 0.0]) * (dz[:, None, None] != 0))
    assert not failing_frames(clean, side, TerminationConfig()).any()
    assert failing_frames(clean, side, TerminationConfig(foot_pos_xy_m=0.25)).sum() == 3


def test_the_cli_scores_the_clips_the_sweep_trains_on(tmp_path, capsys):
    from egohtr_rl.cli import main

    # a window that starts after frame 0: the sweep draws the noise over the whole clip, then cuts
    windowed = tmp_path / "flat_window.toml"
    reference = (ROOT / "assets/demo/flat_cmu_01_01_g1.npz").as_posix()
    windowed.write_text(f'name = "flat_cmu_01_01"\n[motion]\nreference = "{reference}"\nwindow_s = [1.0, 5.0]\n')
    out = tmp_path / "bound"
    argv = ["ablate", "bound", "--task", str(windowed), "--sigmas", "0,0.2", "--seeds", "2", "--out", str(out)]
    assert main(argv) == 0
    with open(out / "termination_bound.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["sigma_m"], r["seed"], r["noise_seed"]) for r in rows] == [
        ("0.0", "0", "1000"),
        ("0.0", "1", "1001"),
        ("0.2", "0", "1000"),
        ("0.2", "1", "1001"),
    ]
    assert [r["first_frame_fails_at"] for r in rows[:2]] == ["", ""]
    assert [float(r["start_frames_clear_pct"]) for r in rows[:2]] == [100.0, 100.0]
    # independently: the sweep's offsets (noise over the whole clip, the task's noise seed), past 0.25 m
    task = load_task(FLAT)
    whole = load_reference(task.reference, task.terrain_mesh).num_frames
    start, frames = 50, 201  # 1.0-5.0 s at 50 fps, both ends included
    for row, seed in zip(rows[2:], (0, 1)):
        dz = iid_offsets(whole, 0.2, np.random.default_rng(noise_seed(seed)))[start : start + frames, 2]
        past = np.flatnonzero(np.abs(dz[1:]) > 0.25) + 1
        assert int(row["first_frame_fails_at"]) == past[0]
        assert np.isclose(float(row["anchor_dz_there_m"]), dz[past[0]], atol=1e-6)
        assert int(row["failing_frames"]) == past.size
        clear = [not (past > f).any() for f in range(frames - 1)]
        assert np.isclose(float(row["start_frames_clear_pct"]), 100 * np.mean(clear))
    table = (out / "termination_bound.md").read_text()
    assert "| `flat_cmu_01_01` | 0 | 0 | reaches the end (frame 200) | 0 | 100.0 % |" in table
    assert all(int(r["frames"]) == frames for r in rows)
    assert "noisy clip (i.i.d. per frame, the sweep's noise seeds)" in table
    assert capsys.readouterr().out.count("wrote ") == 2
    drift = ["ablate", "bound", "--task", str(FLAT), "--sigmas", "0.1", "--seeds", "1", "--noise", "drift"]
    assert main([*drift, "--corr-time", "0.5", "--out", str(tmp_path / "drift")]) == 0
    assert "(drift, 0.5 s correlation, the sweep's" in (tmp_path / "drift" / "termination_bound.md").read_text()
