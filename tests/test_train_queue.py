"""`egohtr-rl train TASK...`: the per-task summary against hand-made runs, the queue's checks of its
options, and a CPU smoke queue of three tiny tasks, two at a time on two fake devices, killed mid-way and
resumed. The same queue on a Ray cluster: test_train_cluster.py and test_train_cluster_killed.py."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest

from egohtr_rl.runner.results import run_result
from egohtr_rl.runner.spec import RunSpec
from egohtr_rl.suite.summary import write_summary
from tests.conftest import DEMO, cli
from tests.halt import halt_env, wait_stopped
from tests.queue_helpers import run_processes, starts, write_task

SMOKE_STEPS = 2048


def fake_run(run_dir: Path, curve: list[tuple[int, float, float]], final: dict) -> None:
    run_dir.mkdir(parents=True)
    with open(run_dir / "metrics.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["env_steps", "wall_s", "success_rate"])
        w.writerows(curve)
    (run_dir / "eval.json").write_text(json.dumps(final))


def test_summary_rows_come_from_each_runs_own_files(tmp_path):
    task = write_task(tmp_path / "a.toml", "a", mesh=str(DEMO / "climb_boxes.obj"))
    flat = write_task(tmp_path / "b.toml", "b")
    runs = [
        RunSpec("a", 0, str(task), run_name="a"),
        RunSpec("b", 0, str(flat), run_name="b"),
        RunSpec("c", 0, str(flat), run_name="c"),
    ]
    # SR 0, 0.4, 0.7, 0.6, 0.9: the mean of the last three first reaches 50 % at the fourth evaluation
    curve = [(0, 0.0, 0.0), (100, 60.0, 0.4), (200, 120.0, 0.7), (300, 180.0, 0.6), (400, 240.0, 0.9)]
    final = {
        "success_rate": 0.875,
        "env_steps": 400,
        "wall_s": 250.0,
        "clip_s": 12.0,
        "device": "NVIDIA H100 80GB HBM3",
        "body_pos_error_mm": 41.5,
        "contact_agreement_pct": 88.0,
        "bins": [{"success_rate": 1.0}, {"success_rate": 0.5}],
    }
    fake_run(tmp_path / "a", curve, final)
    fake_run(tmp_path / "b", [(0, 0.0, 0.0), (100, 50.0, 0.2)], final | {"success_rate": 0.2})
    row = run_result(tmp_path / "a", runs[0])
    assert row.terrain == "climb_boxes.obj" and row.clip_s == 12.0 and row.success_rate == 0.875
    assert (row.env_steps_to_sr50, row.wall_s_to_sr50) == (300.0, 180.0)
    assert (row.best_success_rate, row.env_steps_to_best, row.wall_s_to_best) == (0.9, 400.0, 240.0)
    assert row.bin_success_rate == [1.0, 0.5] and row.device == "NVIDIA H100 80GB HBM3"
    never = run_result(tmp_path / "b", runs[1])
    assert never.terrain == "flat" and never.env_steps_to_sr50 is None and never.wall_s_to_sr50 is None
    write_summary(tmp_path, runs, {"a": row, "b": never})
    summary = json.loads((tmp_path / "results.json").read_text())
    assert [r["task"] for r in summary["tasks"]] == ["a", "b"] and summary["pending"] == ["c"]
    md = (tmp_path / "results.md").read_text()
    assert "| a | climb_boxes.obj | 12.0 | 88 | 100 50 | 0.0 M / 3.0 | 90 at 0.0 M / 4.0 |" in md
    assert "| b | flat |" in md and "never / never" in md and "Pending: c" in md
    with open(tmp_path / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows[0]["bin_success_rate"] == "1.000 0.500" and rows[1]["env_steps_to_sr50"] == ""
    assert (tmp_path / "sr_curves.png").stat().st_size > 0


def test_queue_refuses_two_tasks_with_one_name(tmp_path, capsys):
    from egohtr_rl.cli import main

    a, b = write_task(tmp_path / "a.toml", "same"), write_task(tmp_path / "b.toml", "same")
    assert main(["train", str(a), str(b), "--smoke", "--out", str(tmp_path / "q")]) == 2
    err = capsys.readouterr().err
    assert "b.toml: field 'name': task name 'same' is also the name of" in err and "a.toml" in err
    assert not (tmp_path / "q").exists()


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--gpus-per-run", "0.5"], "field '--gpus-per-run': only with --ray-address"),
        (["--max-retries", "1"], "field '--max-retries': only with --ray-address"),
        (["--ray-address", "127.0.0.1:1", "--runs-per-device", "2"], "field '--runs-per-device': is local"),
        (["--ray-address", "h:1", "--gpus-per-run", "1.5"], "expected a fraction up to 1 or a whole number, got 1.5"),
        (["--ray-address", "127.0.0.1:1"], "'--ray-address': no Ray cluster at '127.0.0.1:1': Connection refused"),
    ],
)
def test_cluster_options_are_checked_before_anything_is_written(tmp_path, capsys, extra, message):
    from egohtr_rl.cli import main

    task = write_task(tmp_path / "a.toml", "a")
    assert main(["train", str(task), "--smoke", "--out", str(tmp_path / "q"), *extra]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "q").exists()


def test_the_ablations_take_the_same_cluster_options(tmp_path, capsys):
    from egohtr_rl.cli import main

    task = write_task(tmp_path / "a.toml", "a")
    argv = ["ablate", "root-noise", "--task", str(task), "--smoke", "--out", str(tmp_path / "q")]
    assert main(argv + ["--max-retries", "2"]) == 2
    assert "field '--max-retries': only with --ray-address" in capsys.readouterr().err
    assert main(argv + ["--ray-address", "127.0.0.1:1", "--gpus-per-run", "0"]) == 2
    assert "field '--ray-address': no Ray cluster at '127.0.0.1:1'" in capsys.readouterr().err
    assert not (tmp_path / "q").exists()


def test_a_resumed_run_keeps_one_curve_row_per_step(tmp_path):
    """Killed after writing a row but before its checkpoint, a run redoes those steps: the redone row
    replaces the rows at or past its step."""
    from egohtr_rl.train.metrics_file import append_metrics, read_metrics

    for steps in (0, 1024, 2048):
        append_metrics(tmp_path, {"env_steps": steps, "wall_s": steps / 100, "success_rate": 0.1})
    append_metrics(tmp_path, {"env_steps": 1024, "wall_s": 30.0, "success_rate": 0.2})  # resumed from step 0
    rows = read_metrics(tmp_path)
    assert [(int(r["env_steps"]), float(r["success_rate"])) for r in rows] == [(0, 0.1), (1024, 0.2)]


@pytest.mark.slow(suite_s=100)
def test_smoke_queue_two_devices_killed_and_resumed(tmp_path):
    tasks = [
        str(write_task(tmp_path / f"{n}.toml", n)) for n in ("a", "b", "c")
    ]  # one clip: one set of compiled programs
    out = tmp_path / "queue"
    cmd = cli("train", *tasks, "--smoke", "--out", str(out))
    env = dict(
        os.environ, CUDA_VISIBLE_DEVICES="0,1", PYTHONUNBUFFERED="1"
    )  # two fake devices (JAX on CPU ignores the pin)
    # c starts when a or b has finished and stops itself after its first checkpoint (tests/halt.py): the
    # queue is killed there, with c mid-way, however fast the machine
    halting = halt_env(env, 0, "c")
    proc = subprocess.Popen(cmd, env=halting, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        stopped = wait_stopped(lambda: run_processes(out / "c"), 1500, alive=lambda: proc.poll() is None)
        assert stopped is not None, proc.stderr.read().decode()[-3000:] if proc.poll() is not None else "timed out"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # the queue and its runs, mid-way
        proc.wait()
    finished = [n for n in "ab" if (out / n / "eval.json").is_file()]
    assert len(finished) >= 1 and not (out / "c" / "eval.json").exists()
    first_log = {n: (out / n / "log.txt").read_text() for n in finished}
    assert {starts(out / n)[0].split("CUDA_VISIBLE_DEVICES=")[1].rstrip(")") for n in "ab"} == {"0", "1"}
    store = tmp_path / "store"  # what a GPU session commits (docs/results/suite)
    done = subprocess.run(cmd + ["--store", str(store)], env=env, capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stderr[-3000:]
    for n in finished:  # never retrained
        assert (out / n / "log.txt").read_text() == first_log[n]
    assert len(starts(out / "c")) == 2  # killed, then resumed
    summary = json.loads((out / "results.json").read_text())
    assert [r["task"] for r in summary["tasks"]] == ["a", "b", "c"] and summary["pending"] == []
    for row in summary["tasks"]:
        final = json.loads((out / row["task"] / "eval.json").read_text())
        assert row["env_steps"] == final["env_steps"] == SMOKE_STEPS
        assert row["success_rate"] == final["success_rate"] and row["body_pos_error_mm"] == final["body_pos_error_mm"]
        assert (
            row["bin_success_rate"] == [b["success_rate"] for b in final["bins"]]
            and row["device"] == final["device"] == "cpu"
        )
        # where its first-frame episodes ended stays in the row, beyond the run directory's life
        ended = [e for e in final["episodes"] if e["group"] == "first_frame" and e["termination"] is not None]
        assert row["first_frame_ends_by_phase"] == final["first_frame_ends_by_phase"]
        assert sum(r["ended"] for r in row["first_frame_ends_by_phase"]) == len(ended)
        steps = [int(r["env_steps"]) for r in csv.DictReader(open(out / row["task"] / "metrics.csv"))]
        assert steps == sorted(set(steps)) and steps[-1] == SMOKE_STEPS  # a resumed curve, no repeated rows
    for name in ("results.csv", "results.md", "sr_curves.png"):
        assert (out / name).stat().st_size > 0 and (store / name).stat().st_size > 0
    assert sorted(p.name for p in (store / "runs").iterdir()) == [
        "a.csv",
        "a.json",
        "b.csv",
        "b.json",
        "c.csv",
        "c.json",
    ]
    # a later session on a fresh machine: only the store is left, and nothing is trained again
    shutil.rmtree(out)
    again = subprocess.run(cmd + ["--store", str(store)], env=env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and "3 of 3 tasks already finished" in again.stdout, again.stderr[-3000:]
    assert not any(p.is_dir() for p in out.iterdir())  # no run directory made
    assert json.loads((out / "results.json").read_text()) == summary


class _Ended:
    """A run process that has already ended with ``returncode``."""

    def __init__(self, returncode: int):
        self.returncode = returncode

    def poll(self) -> int:
        return self.returncode


def test_the_queue_prints_each_start_and_end_when_its_output_is_a_file(tmp_path, monkeypatch, capsys):
    """On the device the queue's output goes to a file, where tqdm's bar is off: the start and end
    lines are all that shows where a sweep is."""
    from egohtr_rl.runner import queue

    codes = {"a__seed0": 0, "b__seed0": 2}
    monkeypatch.setattr(queue, "_spawn", lambda spec, out_dir, device, per: _Ended(codes[spec.name]))
    runs = [RunSpec(arm=arm, seed=0, task="t.toml") for arm in ("a", "b")]
    done = []
    with pytest.raises(queue.RunsFailed, match="b__seed0"):
        queue.run_local(runs, tmp_path, devices=["0"], on_finish=lambda spec, _: done.append(spec.name))
    lines = [line.split(" ", 1)[1] for line in capsys.readouterr().out.splitlines()]
    assert lines == [
        "[0/2 ended] start a__seed0 on device 0",
        "[1/2 ended] end a__seed0",
        "[1/2 ended] start b__seed0 on device 0",
        f"[2/2 ended] failed b__seed0 (exit 2, see {tmp_path / 'b__seed0' / 'log.txt'})",
    ]
    assert done == ["a__seed0"]
