"""benchmarks/sweep_throughput.py: the combined env steps/s of runs trained at once, from their records."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

from tests.conftest import REPO

spec = importlib.util.spec_from_file_location("sweep_throughput", REPO / "benchmarks" / "sweep_throughput.py")
sweep_throughput = importlib.util.module_from_spec(spec)
spec.loader.exec_module(sweep_throughput)


def _run(root, name, started_utc, rows):
    run = root / name
    run.mkdir(parents=True)
    segment = {"start_step": 0, "device": "NVIDIA H200", "started_utc": started_utc}
    (run / "config.json").write_text(json.dumps({"segments": [segment]}))
    lines = ["env_steps,wall_s,interval_steps_per_s"] + [f"{s},{w},{r}" for s, w, r in rows]
    (run / "metrics.csv").write_text("\n".join(lines) + "\n")


def test_two_overlapping_runs_and_a_later_one(tmp_path):
    # a: 0-100 s, 30 M; b: 50-150 s, 20 M; c: 200-260 s, 10 M -> 60 M over 260 s, at most 2 at once
    _run(tmp_path, "a", "2026-12-24T06:00:00+00:00", [(0, 10, 0), (30e6, 100, 3e5)])
    _run(tmp_path, "b", "2026-12-24T06:00:50+00:00", [(20e6, 100, 2e5)])
    _run(tmp_path, "sub/c", "2026-12-24T06:03:20+00:00", [(10e6, 60, 1.7e5)])
    (tmp_path / "no_records").mkdir()  # a run that has not evaluated yet is left out
    c = sweep_throughput.combined(sweep_throughput.run_spans(tmp_path))
    assert (c["runs"], c["most_at_once"], c["env_steps"], c["span_s"]) == (3, 2, 60e6, 260.0)
    assert abs(c["env_steps_per_s"] - 60e6 / 260) < 1e-6


def test_the_command_prints_the_total_and_refuses_a_missing_directory(tmp_path):
    _run(tmp_path, "a", "2026-12-24T06:00:00+00:00", [(30e6, 100, 3e5)])
    script = str(REPO / "benchmarks" / "sweep_throughput.py")
    done = subprocess.run([sys.executable, script, str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "combined: 1 runs (at most 1 at once), 30.0 M env steps in 100 s = 300 k env steps/s" in done.stdout
    missing = subprocess.run([sys.executable, script, str(tmp_path / "nope")], capture_output=True, text=True)
    assert missing.returncode == 2 and "nope: not a directory" in missing.stderr and "Traceback" not in missing.stderr


def test_since_counts_a_resumed_run_from_its_resume_only(tmp_path):
    # a: 30 M in 100 s on day 1, resumed on day 2 from its 30 M checkpoint to 50 M at 180 s summed wall;
    # b: day 1 only. Since day 2: a's 20 M over its 80 s there, b left out.
    _run(tmp_path, "a", "2026-12-24T06:00:00+00:00", [(0, 10, 0), (30e6, 100, 3e5), (50e6, 180, 2.5e5)])
    config = json.loads((tmp_path / "a" / "config.json").read_text())
    config["segments"].append({"start_step": 30e6, "device": "NVIDIA H100", "started_utc": "2026-12-25T07:00:00+00:00"})
    (tmp_path / "a" / "config.json").write_text(json.dumps(config))
    _run(tmp_path, "b", "2026-12-24T06:00:30+00:00", [(20e6, 100, 2e5)])
    day2 = sweep_throughput.datetime.fromisoformat("2026-12-25T06:59:00+00:00").timestamp()
    (span,) = sweep_throughput.run_spans(tmp_path, day2)
    assert (span["run"], span["env_steps"], span["end_s"] - span["start_s"], span["device"]) == (
        "a",
        20e6,
        80.0,
        "NVIDIA H100",
    )
    c = sweep_throughput.combined(sweep_throughput.run_spans(tmp_path))  # no since: from each first start
    assert (c["runs"], c["env_steps"], c["span_s"]) == (2, 70e6, 180.0)
    script = str(REPO / "benchmarks" / "sweep_throughput.py")
    bad = subprocess.run(
        [sys.executable, script, str(tmp_path), "--since-utc", "yesterday"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "--since-utc 'yesterday': expected an ISO time" in bad.stderr
