"""benchmarks/peers/time_to_sr.py: what a training of mjlab_gpu.sh came to (speed, peak memory, the
wall-clock from launch to SR >= 0.8), from job folders laid out as the device sends them back."""

from __future__ import annotations

import csv
import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO
from tests.test_peer_mjlab_eval import ev, metadata, mjlab_src, model, save_motion, standing_motion, write_policy

_spec = importlib.util.spec_from_file_location("time_to_sr", REPO / "benchmarks" / "peers" / "time_to_sr.py")
tts = importlib.util.module_from_spec(_spec)
sys.modules["time_to_sr"] = tts  # its worker function is pickled by module name
_spec.loader.exec_module(tts)

__all__ = ["mjlab_src", "model"]  # fixtures, used by name


def _launch(job: Path, system: str, launch_s: float = 1_800_000_000.0) -> None:
    job.mkdir(parents=True)
    (job / "launch_s").write_text(f"{launch_s}\n")
    record = {
        "system": system,
        "envs": 4096,
        "steps_budget": 30_000_000,
        "command": "x",
        "gpu": "NVIDIA H100, 81559 MiB",
    }
    (job / "launch.json").write_text(json.dumps(record | {"launched_utc": "2027-01-15T08:00:00+00:00"}))
    (job / "gpu_mem.csv").write_text("500\n1500\n9000\n[N/A]\n8000\n")


def test_ours_points_are_its_evaluations_at_their_wall_clock_since_launch(tmp_path, capsys):
    job = tmp_path / "ours_4096"
    _launch(job, "ours")  # 2027-01-15T08:00:00 UTC
    run = job / "run"
    run.mkdir()
    segment = {"start_step": 0, "device": "NVIDIA H100", "started_utc": "2027-01-15T08:00:12+00:00"}
    (run / "config.json").write_text(json.dumps({"segments": [segment]}))
    rows = [(0, 5, 0, 0.0), (10e6, 50, 3.0e5, 0.5), (20e6, 90, 3.2e5, 0.85), (30e6, 130, 3.4e5, 0.9)]
    with open(run / "metrics.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["env_steps", "wall_s", "interval_steps_per_s", "success_rate", "body_pos_error_mm"])
        w.writerows([(s, t, r, sr, 40.0) for s, t, r, sr in rows])
    out = tts.ours_job(job)
    assert [p["elapsed_s"] for p in out["points"]] == [17.0, 62.0, 102.0, 142.0]  # 12 s from launch to start
    assert (out["wall_s_to_sr80"], out["env_steps_to_sr80"]) == (102.0, 20e6)
    assert out["peak_gpu_memory_mib"] == 8500.0  # 9000 less the 500 before launch; "[N/A]" skipped
    assert tts.main(["peak", str(job)]) == 0  # what a device call prints for the job
    assert capsys.readouterr().out == "peak GPU memory.used above idle: 8500 MiB\n"
    assert out["env_steps_per_s_median_2nd_half"] == 3.3e5  # the median of 3.2e5 and 3.4e5
    assert out["env_steps_per_s_from_launch"] == pytest.approx(30e6 / 142.0)
    row = tts.table([out]).splitlines()[2]
    assert row.startswith(
        "| egohtr-rl | 4,096 | NVIDIA H100 | 330 k | 211 k | 8500 | 102 | 20.0 M | 30.0 M | 0.900 | 40 |"
    )
    (tmp_path / "ours.json").write_text(json.dumps(out))
    png = tmp_path / "figure" / "sr.png"
    png.parent.mkdir()
    assert tts.main(["plot", str(tmp_path / "ours.json"), "--out", str(png)]) == 0
    import imageio.v3 as iio

    image = iio.imread(png)
    assert image.shape[:2] == (440, 1210)  # 11 x 4 in at 110 dpi
    assert [p.name for p in png.parent.iterdir()] == ["sr.png"]  # written whole, no temporary left


def test_plot_styles_give_each_system_a_colour_and_each_env_count_a_line_style():
    runs = [dict(system=s, envs=e) for s, e in [("mjlab", 4096), ("ours", 4096), ("mjlab", 8192), ("ours", 8192)]]
    styles = tts.line_styles(runs)
    assert [(st["color"], st["ls"]) for st in styles] == [("C0", "-"), ("C1", "-"), ("C0", "--"), ("C1", "--")]


def test_mjlab_points_replay_each_snapshot_at_its_checkpoints_env_steps(model, mjlab_src, tmp_path):
    """Two snapshots: one whose policy outputs 0 (held at mjlab's default pose) and one that pushes
    every joint hard; each point's SR is what mjlab_eval gives that file, its env steps what mjlab's
    log says at the checkpoint's iteration."""
    job = tmp_path / "mjlab_4096"
    _launch(job, "mjlab")
    motion = standing_motion(model, 25)
    save_motion(job / "motion.npz", motion)
    snaps = job / "snapshots"
    snaps.mkdir()
    write_policy(snaps / "t40.0.onnx", model, motion, metadata(model))
    write_policy(snaps / "t80.0.onnx", model, motion, metadata(model), weights=[[5.0] * 29] * 160)
    (snaps / "index.csv").write_text("elapsed_s,iteration,file\n40.0,0,t40.0.onnx\n80.0,5,t80.0.onnx\n")
    rows = [{"iteration": i, "iterations": 6, "env_steps": (i + 1) * 98304.0, "steps_per_s": 2e5 + i} for i in range(6)]
    (job / "rows.json").write_text(json.dumps(rows))
    out = tts.mjlab_job(job, mjlab_src, trials=4, seed=3, task=REPO / "tasks" / "flat_cmu_01_01.toml", workers=2)
    expect = [
        ev.evaluate(snaps / f, job / "motion.npz", mjlab_src, 4, 3, REPO / "tasks" / "flat_cmu_01_01.toml")
        for f in ("t40.0.onnx", "t80.0.onnx")
    ]
    assert [p["success_rate"] for p in out["points"]] == [e["success_rate"] for e in expect]
    assert [p["env_steps"] for p in out["points"]] == [98304.0, 6 * 98304.0]
    assert [p["elapsed_s"] for p in out["points"]] == [40.0, 80.0]
    assert out["env_steps_per_s_median_2nd_half"] == 2e5 + 4  # the median of iterations 3, 4, 5
    reached = tts.first_reaching(out["points"])
    assert out["wall_s_to_sr80"] == (reached["elapsed_s"] if reached else None)


def test_first_reaching_and_a_job_without_its_files(tmp_path, capsys):
    points = [
        {"elapsed_s": 30.0, "success_rate": 0.9},
        {"elapsed_s": 10.0, "success_rate": 0.5},
        {"elapsed_s": 20.0, "success_rate": 0.8},
    ]
    assert tts.first_reaching(points)["elapsed_s"] == 20.0
    assert tts.first_reaching(points, 0.95) is None
    job = tmp_path / "mjlab_4096"
    _launch(job, "mjlab")
    (job / "rows.json").write_text("[]")
    assert tts.main(["mjlab", str(job), "--mjlab-src", str(tmp_path)]) == 2
    assert f"{job / 'snapshots' / 'index.csv'}: missing (unpack the call's snapshots-K.tar" in capsys.readouterr().err
    shutil.rmtree(job)
    assert tts.main(["ours", str(job)]) == 2
    assert f"{job / 'launch.json'}: missing" in capsys.readouterr().err
