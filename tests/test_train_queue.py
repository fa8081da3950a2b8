"""`egohtr-rl train TASK...`: the per-task summary against hand-made runs; a CPU smoke queue of three
tiny tasks, two at a time on two fake devices, killed mid-way and resumed; and the same queue on a real
three-node Ray cluster on loopback, one of whose workers is killed mid-run."""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from egohtr_rl.runner.results import run_result
from egohtr_rl.runner.spec import RunSpec
from egohtr_rl.suite.summary import write_summary
from tests.conftest import DEMO
from tests.ray_cluster import LocalRayCluster

SMOKE_STEPS = 2048
# the local smoke queue's results.json, for the cluster queue to compare its table with
LOCAL_SUMMARY: dict = {}


def write_task(path: Path, name: str, mesh: str | None = None) -> Path:
    terrain = f'\n[terrain]\nmesh = "{mesh}"\n' if mesh else ""
    path.write_text(f'name = "{name}"\n[motion]\nreference = "{DEMO / "flat_cmu_01_01_g1.npz"}"\n{terrain}')
    return path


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


def _starts(run_dir: Path) -> list[str]:
    return [line for line in (run_dir / "log.txt").read_text().splitlines() if line.startswith("--- ")]


@pytest.mark.slow
def test_smoke_queue_two_devices_killed_and_resumed(tmp_path):
    tasks = [
        str(write_task(tmp_path / f"{n}.toml", n)) for n in ("a", "b", "c")
    ]  # one clip: one set of compiled programs
    out = tmp_path / "queue"
    cmd = [sys.executable, "-m", "egohtr_rl.cli", "train", *tasks, "--smoke", "--out", str(out)]
    env = dict(
        os.environ, CUDA_VISIBLE_DEVICES="0,1", PYTHONUNBUFFERED="1"
    )  # two fake devices (JAX on CPU ignores the pin)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 1500
    while time.time() < deadline and proc.poll() is None and not (out / "c" / "log.txt").is_file():
        time.sleep(0.2)  # c starts when a or b has finished; it imports JAX and compiles for seconds before training
    assert proc.poll() is None, proc.stderr.read().decode()[-3000:]
    os.killpg(proc.pid, signal.SIGKILL)  # the queue and its runs, mid-way
    proc.wait()
    finished = [n for n in "ab" if (out / n / "eval.json").is_file()]
    assert len(finished) >= 1 and not (out / "c" / "eval.json").exists()
    first_log = {n: (out / n / "log.txt").read_text() for n in finished}
    assert {_starts(out / n)[0].split("CUDA_VISIBLE_DEVICES=")[1].rstrip(")") for n in "ab"} == {"0", "1"}
    store = tmp_path / "store"  # what a GPU session commits (docs/results/suite)
    done = subprocess.run(cmd + ["--store", str(store)], env=env, capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stderr[-3000:]
    for n in finished:  # never retrained
        assert (out / n / "log.txt").read_text() == first_log[n]
    assert len(_starts(out / "c")) == 2  # killed, then resumed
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
    LOCAL_SUMMARY.update(summary)


# --- the same queue on a Ray cluster -----------------------------------------------------------------

# Long enough that a mid-run checkpoint (every 2048 steps) leaves time to kill the run before it ends.
CLUSTER_STEPS = 8192
CLUSTER_EVALS = 4


@pytest.fixture(scope="module")
def ray_cluster():
    """A head with no CPU (it schedules, never trains) and two 1-CPU workers; stopped also on failure."""
    with LocalRayCluster(head_cpus=0, workers=(1, 1)) as cluster:
        yield cluster


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "egohtr_rl.cli", *args]


@pytest.mark.slow
def test_a_run_asking_for_a_gpu_is_refused_by_a_cpu_only_cluster(tmp_path, ray_cluster):
    task = write_task(tmp_path / "a.toml", "a")
    out = tmp_path / "q"
    cmd = _cli("train", str(task), "--smoke", "--out", str(out), "--ray-address", ray_cluster.address)
    done = subprocess.run(
        cmd + ["--gpus-per-run", "1"], cwd=tmp_path, env=ray_cluster.env, capture_output=True, text=True, timeout=300
    )
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr[-3000:]
    assert "field '--gpus-per-run': no node of the Ray cluster at 127.0.0.1:" in lines[0]
    assert "asking for 1 GPU and 1 CPU" in lines[0] and lines[0].count(" 0 GPU") == 3  # the three nodes named
    assert sorted(tmp_path.iterdir()) == [task]  # nothing written: no --out, no log, nothing in the cwd


@pytest.mark.slow
def test_every_node_must_read_the_runs_inputs(tmp_path, ray_cluster):
    """The storage check's probes run on each node that can hold a run; a file one node cannot read is
    named with that node, and the sentinels are cleaned up either way."""
    script = f"""
import sys
from pathlib import Path
from egohtr_rl.errors import InputError
from egohtr_rl.runner.cluster import RayOptions, check_shared, connect
cluster = connect(RayOptions({ray_cluster.address!r}, gpus_per_run=0))
print(len(cluster.nodes), len(cluster.run_nodes()))
out = Path({str(tmp_path)!r})
check_shared(cluster, out, [Path({str(DEMO / "flat_cmu_01_01_g1.npz")!r})])
print("shared")
try:
    check_shared(cluster, out, [out / "missing.npz"])
except InputError as err:
    print(err)
"""
    done = subprocess.run(
        [sys.executable, "-c", script], env=ray_cluster.env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.strip().splitlines()
    assert lines[0] == "3 2" and lines[1] == "shared"
    assert re.fullmatch(
        rf"{re.escape(str(tmp_path / 'missing.npz'))}: not readable on node \S+/[0-9a-f]{{8}} \([\d.]+\): "
        r"every node needs the task files and their inputs at the same path",
        lines[2],
    ), lines[2]
    assert list(tmp_path.iterdir()) == []  # the sentinel and the nodes' answers removed


def _checkpoint_steps(run_dir: Path) -> list[int]:
    return sorted(int(p.name.split("_")[1].split(".")[0]) for p in (run_dir / "checkpoints").glob("step_*"))


def _mid_run(out: Path) -> tuple[str, int] | None:
    """A run past its first checkpoint after step 0 and not finished, and the pid of its Ray worker."""
    for name in "abc":
        run_dir = out / name
        if (run_dir / "eval.json").exists() or not (run_dir / "checkpoints").is_dir():
            continue
        if any(0 < s < CLUSTER_STEPS for s in _checkpoint_steps(run_dir)):
            pid = re.findall(r"Ray worker pid (\d+)", (run_dir / "log.txt").read_text())[-1]
            return name, int(pid)
    return None


def _stopped_mid_run(out: Path) -> tuple[str, int, int] | None:
    """A run seen mid-way (``_mid_run``) and then stopped (SIGSTOP), so that it cannot finish before its
    worker is killed: its name, its worker's pid and its own pid. None if it ended in between (it is then
    let go on)."""
    seen = _mid_run(out)
    if seen is None:
        return None
    name, worker_pid = seen
    children = _run_processes(out / name)
    if len(children) != 1:
        return None
    (child,) = children
    try:
        os.kill(child, signal.SIGSTOP)
    except ProcessLookupError:
        return None
    if (out / name / "eval.json").exists() or not Path(f"/proc/{child}").exists():
        if Path(f"/proc/{child}").exists():
            os.kill(child, signal.SIGCONT)
        return None
    return name, worker_pid, child


@pytest.mark.slow
def test_cluster_queue_survives_a_killed_worker(tmp_path, ray_cluster):
    tasks = [str(write_task(tmp_path / f"{n}.toml", n)) for n in "abc"]  # one clip: one set of compiled programs
    out, store = tmp_path / "queue", tmp_path / "store"
    cmd = _cli("train", *tasks, "--smoke", "--steps", str(CLUSTER_STEPS), "--set", f"ppo.num_evals={CLUSTER_EVALS}")
    cmd += ["--out", str(out), "--store", str(store), "--ray-address", ray_cluster.address, "--gpus-per-run", "0"]
    log = open(tmp_path / "driver.log", "w")
    t0 = time.time()
    proc = subprocess.Popen(cmd + ["--max-retries", "2"], env=ray_cluster.env, stdout=log, stderr=subprocess.STDOUT)
    try:
        victim = None
        while victim is None and proc.poll() is None and time.time() - t0 < 1200:
            victim = _stopped_mid_run(out)
            time.sleep(0.2)
        assert victim is not None, (tmp_path / "driver.log").read_text()[-3000:]
        name, worker_pid, child = victim
        killed_at = _checkpoint_steps(out / name)[-1]
        assert 0 < killed_at < CLUSTER_STEPS and not (out / name / "eval.json").exists()
        os.kill(worker_pid, signal.SIGKILL)  # the Ray worker running the task; its (stopped) run dies with it
        assert _gone({child}, 10.0)
        assert proc.wait(timeout=1500) == 0, (tmp_path / "driver.log").read_text()[-3000:]
    finally:
        if proc.poll() is None:
            proc.kill()
    driver = (tmp_path / "driver.log").read_text()
    print(f"cluster queue: {time.time() - t0:.0f} s for 3 runs of {CLUSTER_STEPS} env steps, {name} killed")
    assert "Ray cluster at 127.0.0.1:" in driver and "3 nodes; each run asks for 1 CPU, 0 GPU" in driver
    # the killed run started twice and its second start resumed from the checkpoint it had written
    starts = _starts(out / name)
    assert len(starts) == 2 and all("Ray worker pid" in s for s in starts)
    after = (out / name / "log.txt").read_text().split(starts[1])[1]
    resumed = re.search(r"resuming from checkpoint step_\d+\.\w+ at ([\d,]+) env steps", after)
    assert resumed and int(resumed.group(1).replace(",", "")) >= killed_at > 0
    summary = json.loads((out / "results.json").read_text())
    nodes = {n for n in re.findall(r"^  (\S+/[0-9a-f]{8}) \(", driver, re.M)}
    assert len(nodes) == 3
    for row in summary["tasks"]:
        final = json.loads((out / row["task"] / "eval.json").read_text())
        assert row["env_steps"] == final["env_steps"] == CLUSTER_STEPS and row["node"] in nodes
        steps = [int(r["env_steps"]) for r in csv.DictReader(open(out / row["task"] / "metrics.csv"))]
        assert steps == sorted(set(steps)) and steps[-1] == CLUSTER_STEPS  # no repeated curve rows
        if row["task"] != name:
            assert len(_starts(out / row["task"])) == 1  # trained once
    # the same table as the local queue's over the same tasks: same rows, same keys
    local = LOCAL_SUMMARY or _local_summary(tmp_path / "local", tasks)
    assert [r["task"] for r in summary["tasks"]] == [r["task"] for r in local["tasks"]] == ["a", "b", "c"]
    assert [sorted(r) for r in summary["tasks"]] == [sorted(r) for r in local["tasks"]]
    assert summary["pending"] == local["pending"] == []
    assert sorted(p.name for p in (store / "runs").iterdir()) == [f"{n}.{e}" for n in "abc" for e in ("csv", "json")]


def _run_processes(run_dir: Path) -> set[int]:
    """The pids of the run processes (``runner.run_one``) training in ``run_dir``."""
    found = set()
    for entry in Path("/proc").iterdir():
        try:
            args = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"egohtr_rl.runner.run_one" in args and str(run_dir).encode() in args:
            found.add(int(entry.name))
    return found


def _gone(pids: set[int], timeout_s: float) -> bool:
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if not any(Path(f"/proc/{p}").exists() for p in pids):
            return True
        time.sleep(0.2)
    return False


@pytest.mark.slow
def test_a_cluster_run_failing_on_its_input_is_not_retried(tmp_path, ray_cluster):
    (tmp_path / "broken.obj").write_text("not a mesh\n")  # read by the run on its node, not by the driver
    task = write_task(tmp_path / "d.toml", "d", mesh="broken.obj")
    out = tmp_path / "q"
    cmd = _cli("train", str(task), "--smoke", "--out", str(out), "--ray-address", ray_cluster.address)
    cmd += ["--gpus-per-run", "0", "--max-retries", "2"]
    done = subprocess.run(cmd, env=ray_cluster.env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 1, done.stderr[-3000:]
    assert re.search(
        r"runs failed: d \(on node \S+/[0-9a-f]{8}: exit 2: egohtr-rl train: error: "
        + re.escape(f"{tmp_path / 'broken.obj'}: field 'faces': the mesh is empty)"),
        done.stderr,
    ), done.stderr[-3000:]
    assert len(_starts(out / "d")) == 1  # not retried
    assert json.loads((out / "results.json").read_text()) == {"tasks": [], "pending": ["d"]}


# Runs that cannot end before the Ctrl-C (a smoke run steps MuJoCo's C physics and ends its 2048 steps in
# seconds), so that a driver which missed the signal cannot pass for one that handled it by exiting 0 once
# they end; the budget stops them should the test fail.
ENDLESS_STEPS = 100_000_000
ENDLESS_BUDGET_MIN = 20


def _worker_pids(run_dir: Path) -> set[int]:
    return {int(p) for p in re.findall(r"Ray worker pid (\d+)", (run_dir / "log.txt").read_text())}


def _start_as_from_a_terminal(cmd: list[str], **kwargs) -> subprocess.Popen:
    """``Popen`` with SIGINT at its default in the child, as a shell in a terminal starts a command. A test
    session started in the background (``pytest &``, nohup, a CI runner) has SIGINT ignored, a child
    inherits that, and Python then never turns a Ctrl-C into KeyboardInterrupt: the driver would go on
    and exit 0 once its runs end. A handler (unlike SIG_IGN) is reset to the default at exec."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(cmd, **kwargs)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _ignores_sigint(pid: int) -> bool:
    ignored = next(line for line in Path(f"/proc/{pid}/status").read_text().splitlines() if line.startswith("SigIgn"))
    return bool(int(ignored.split()[1], 16) & (1 << (signal.SIGINT - 1)))


@pytest.mark.slow
def test_ctrl_c_on_the_driver_cancels_the_clusters_runs(tmp_path, ray_cluster):
    tasks = [str(write_task(tmp_path / f"{n}.toml", n)) for n in "ef"]
    out = tmp_path / "q"
    cmd = _cli("train", *tasks, "--smoke", "--steps", str(ENDLESS_STEPS), "--time-budget-min", str(ENDLESS_BUDGET_MIN))
    cmd += ["--out", str(out), "--ray-address", ray_cluster.address, "--gpus-per-run", "0"]
    log = open(tmp_path / "driver.log", "w")
    proc = _start_as_from_a_terminal(cmd, env=ray_cluster.env, stdout=log, stderr=subprocess.STDOUT)
    try:
        assert not _ignores_sigint(proc.pid)
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None and not all(_run_processes(out / n) for n in "ef"):
            time.sleep(0.2)
        children = _run_processes(out / "e") | _run_processes(out / "f")
        assert len(children) == 2, (tmp_path / "driver.log").read_text()[-3000:]
        workers = _worker_pids(out / "e") | _worker_pids(out / "f")
        assert len(workers) == 2
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=120) == 130, (tmp_path / "driver.log").read_text()[-3000:]
    finally:
        if proc.poll() is None:
            proc.kill()
    driver = (tmp_path / "driver.log").read_text()
    assert "cancelled 2 runs on the cluster" in driver and "interrupted" in driver.splitlines()
    # nothing goes on training without its queue: the runs and the Ray workers that ran them are gone,
    # and no retry starts them again
    assert _gone(children | workers, 30.0)
    time.sleep(3.0)
    assert not _run_processes(out / "e") | _run_processes(out / "f")
    for n in "ef":
        assert len(_starts(out / n)) == 1 and not (out / n / "eval.json").exists()
    assert json.loads((out / "results.json").read_text()) == {"tasks": [], "pending": ["e", "f"]}


def _local_summary(out: Path, tasks: list[str]) -> dict:
    """The local queue's table over ``tasks`` (when the local test did not run in this session)."""
    done = subprocess.run(_cli("train", *tasks, "--smoke", "--out", str(out)), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads((out / "results.json").read_text())
