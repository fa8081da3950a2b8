"""A resumable queue of training runs: local subprocesses pinned to devices, or Ray tasks.

A finished run (``spec.is_finished``) is never retrained; a killed run resumes from its checkpoint.
Each local run is a subprocess of ``python -m egohtr_rl.runner.run_one RUN_DIR`` pinned to one device
(``CUDA_VISIBLE_DEVICES``), so runs never share GPU memory unless ``runs_per_device`` asks for it.
``on_finish(spec, run_dir)`` is called in this process as each run ends successfully, so summaries
can be updated while the rest of the queue trains. ``run_with_results`` adds the results rows
(``runner.results.RunResult``) of ``train TASK...`` and ``ablate``: from a store, from runs finished
earlier, and from each run as it ends.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

from tqdm import tqdm

from egohtr_rl.errors import InputError
from egohtr_rl.runner.results import RunResult, run_result
from egohtr_rl.runner.run_one import run_spec
from egohtr_rl.runner.spec import RunSpec, is_finished, write_spec
from egohtr_rl.runner.store import ResultStore

OnFinish = Callable[[RunSpec, Path], None]


class RunsFailed(Exception):
    """Some runs of a queue exited with an error; the others finished."""


def local_devices() -> list[str]:
    """Device ids to pin runs to: the visible GPUs, else one CPU slot."""
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    if visible:
        return [d for d in visible.split(",") if d.strip()]
    try:
        out = subprocess.run(
            ["nvidia-smi", "--query-gpu=index", "--format=csv,noheader"], capture_output=True, text=True, timeout=20
        )
        ids = [line.strip() for line in out.stdout.splitlines() if line.strip()]
        if out.returncode == 0 and ids:
            return ids
    except (OSError, subprocess.TimeoutExpired):
        pass
    return ["cpu"]


def assign(runs: list[RunSpec], devices: list[str], runs_per_device: int = 1) -> list[list[RunSpec]]:
    """Round-robin queues: queue i runs on slot i (device i // runs_per_device)."""
    slots = len(devices) * runs_per_device
    queues: list[list[RunSpec]] = [[] for _ in range(slots)]
    for i, run in enumerate(runs):
        queues[i % slots].append(run)
    return queues


def child_env(env: dict, device: str, runs_per_device: int = 1) -> dict:
    """The environment of a run pinned to ``device``; packed runs split its memory instead of each taking 75 %."""
    env = dict(env)
    if device != "cpu":
        env["CUDA_VISIBLE_DEVICES"] = device
        if runs_per_device > 1:
            env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{0.9 / runs_per_device:.3f}")
    return env


def unfinished(runs: list[RunSpec], out_dir: Path) -> list[RunSpec]:
    return [r for r in runs if not is_finished(out_dir / r.name, r)]


def run_local(
    runs: list[RunSpec],
    out_dir: Path,
    runs_per_device: int = 1,
    devices: list[str] | None = None,
    on_finish: OnFinish | None = None,
) -> None:
    """Run every unfinished run as a subprocess, ``runs_per_device`` at a time per device."""
    devices = devices or local_devices()
    todo = unfinished(runs, out_dir)
    queues = assign(todo, devices, runs_per_device)
    procs: dict[int, tuple[subprocess.Popen, RunSpec]] = {}
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), desc="runs", unit="run", disable=None)
    failures = []
    while any(queues) or procs:
        for slot, queue in enumerate(queues):
            if slot not in procs and queue:
                spec = queue.pop(0)
                procs[slot] = (_spawn(spec, out_dir, devices[slot // runs_per_device], runs_per_device), spec)
                bar.set_postfix_str(", ".join(s.name for _, s in procs.values()))
        time.sleep(0.5)
        for slot in list(procs):
            proc, spec = procs[slot]
            if proc.poll() is None:
                continue
            del procs[slot]
            bar.update(1)
            if proc.returncode != 0:
                failures.append(f"{spec.name} (exit {proc.returncode}, see {out_dir / spec.name / 'log.txt'})")
            elif on_finish is not None:
                on_finish(spec, out_dir / spec.name)
    bar.close()
    if failures:
        raise RunsFailed("runs failed: " + "; ".join(failures))


def _spawn(spec: RunSpec, out_dir: Path, device: str, runs_per_device: int = 1) -> subprocess.Popen:
    run_dir = out_dir / spec.name
    run_dir.mkdir(parents=True, exist_ok=True)
    write_spec(run_dir, spec)
    env = child_env(dict(os.environ), device, runs_per_device)
    log = open(run_dir / "log.txt", "a")
    log.write(
        f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} start on device {device} "
        f"(CUDA_VISIBLE_DEVICES={env.get('CUDA_VISIBLE_DEVICES', '')})\n"
    )
    log.flush()
    cmd = [sys.executable, "-m", "egohtr_rl.runner.run_one", str(run_dir)]
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)


def run_ray(runs: list[RunSpec], out_dir: Path, address: str, on_finish: OnFinish | None = None) -> None:
    """One Ray task (1 GPU) per unfinished run; the run directories live on a shared file system."""
    try:  # lazy: Ray is the optional [ray] extra
        import ray
    except ImportError:
        raise InputError(None, "--ray-address", "Ray is not installed: pip install 'egohtr-rl[ray]'") from None
    ray.init(address=address)
    remote = ray.remote(num_gpus=1)(lambda d, s: str(run_spec(Path(d), RunSpec(**s))))
    pending = {remote.remote(str(out_dir / r.name), asdict(r)): r for r in unfinished(runs, out_dir)}
    failures = []
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        spec = pending.pop(done[0])
        try:
            ray.get(done[0])
        except Exception as err:  # a run's failure is reported with the others, the queue goes on
            failures.append(f"{spec.name} ({type(err).__name__}: {err})")
            continue
        if on_finish is not None:
            on_finish(spec, out_dir / spec.name)
    if failures:
        raise RunsFailed("runs failed: " + "; ".join(failures))


def run_with_results(
    runs: list[RunSpec],
    out_dir: Path,
    store: ResultStore | None = None,
    on_change: Callable[[dict[str, RunResult]], None] | None = None,
    runs_per_device: int = 1,
    ray_address: str | None = None,
    noun: str = "runs",
    prepare: Callable[[list[RunSpec]], None] | None = None,
) -> dict[str, RunResult]:
    """Run every run that has no results row yet; returns run name -> ``RunResult``.

    Rows come from ``store`` (if given), then from runs already finished in ``out_dir``, then from
    each run as it ends (``runner.results.run_result``), and go into the store. ``on_change(rows)`` is
    called as each run ends and once when the queue stops, also when runs failed (``RunsFailed`` is
    raised after it). ``prepare(runs)`` makes the inputs of the runs about to train (an ablation's
    noisy clips, say), so that a run already stored needs none.
    """
    if store is not None and (legacy := store.legacy_rows()):
        print(
            f"{store.runs_dir}: {len(legacy)} rows from an earlier egohtr-rl (no 'format'): those runs are trained "
            "again"
        )
    rows = {r.name: row for r in runs if store is not None and (row := store.get(r)) is not None}

    def add(spec: RunSpec, run_dir: Path) -> None:
        row = run_result(run_dir, spec)
        if row is None:
            raise RunsFailed(f"{spec.name} finished without {run_dir / 'eval.json'}")
        rows[spec.name] = row
        if store is not None:
            store.put(spec, row)

    for r in runs:  # finished here earlier, not stored yet
        if r.name not in rows and is_finished(out_dir / r.name, r):
            add(r, out_dir / r.name)

    def on_finish(spec: RunSpec, run_dir: Path) -> None:
        add(spec, run_dir)
        if on_change is not None:
            on_change(rows)

    todo = [r for r in runs if r.name not in rows]
    if len(todo) < len(runs):
        print(f"{len(runs) - len(todo)} of {len(runs)} {noun} already finished: skipped")
    if prepare is not None:
        prepare(todo)
    try:
        if ray_address:
            run_ray(todo, out_dir, ray_address, on_finish=on_finish)
        else:
            run_local(todo, out_dir, runs_per_device, on_finish=on_finish)
    finally:
        if on_change is not None:
            on_change(rows)  # also when some runs failed: the finished ones are kept
    return rows
