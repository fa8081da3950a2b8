"""benchmarks/compare_curves.py: the x of each run's rows on either axis, and the PNG it writes."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

from tests.conftest import REPO

spec = importlib.util.spec_from_file_location("compare_curves", REPO / "benchmarks" / "compare_curves.py")
compare_curves = importlib.util.module_from_spec(spec)
spec.loader.exec_module(compare_curves)

RUN = REPO / "docs" / "results" / "demo_fixes" / "defaults_foot_xy_h200"  # the 15-minute H200 run


def test_the_x_axis_is_env_steps_in_millions_or_wall_clock_in_minutes():
    rows = [{"env_steps": "318898176", "wall_s": "906.12"}, {"env_steps": "0", "wall_s": "17.34"}]
    assert compare_curves.x_values(rows, "steps") == ([318.898176, 0.0], "env steps (M)")
    xs, label = compare_curves.x_values(rows, "wall")
    assert label == "training wall-clock (min)" and xs == [906.12 / 60, 17.34 / 60]


def test_it_plots_committed_runs_on_the_wall_clock(tmp_path):
    out = tmp_path / "curves.png"
    cmd = [sys.executable, str(REPO / "benchmarks" / "compare_curves.py"), "--out", str(out), "--x", "wall"]
    proc = subprocess.run([*cmd, f"H200={RUN}", f"H100={RUN.parent / 'limit_covers_ref_h100'}"], capture_output=True)
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and b"wrote" in proc.stdout


def test_a_label_may_hold_an_equals_sign_and_a_folder_without_metrics_is_refused(tmp_path):
    out = tmp_path / "curves.png"
    cmd = [sys.executable, str(REPO / "benchmarks" / "compare_curves.py"), "--out", str(out)]
    ok = subprocess.run([*cmd, f"sigma=0.05={RUN}"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    proc = subprocess.run([*cmd, f"sigma=0.05={tmp_path / 'none'}"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert f"{tmp_path / 'none'}: no metrics.csv rows (expected a run directory)" in proc.stderr
