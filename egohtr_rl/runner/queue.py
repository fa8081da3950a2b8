"""A resumable queue of training runs: local subprocesses pinned to devices, or Ray tasks (``runner.cluster``).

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
import time
from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm

from egohtr_rl.runner.cluster import Cluster, run_cluster
from egohtr_rl.runner.process import child_env, exit_reason, start_run
from egohtr_rl.runner.results import RunResult, run_result
from egohtr_rl.runner.spec import RunSpec, is_finished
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


def unfinished(runs: list[RunSpec], out_dir: Path) -> list[RunSpec]:
    return [r for r in runs if not is_finished(out_dir / r.name, r)]


def run_local(
    runs: list[RunSpec],
    out_dir: Path,
    runs_per_device: int = 1,
    devices: list[str] | None = None,
    on_finish: OnFinish | None = None,
) -> None:
    """Run every unfinished run as a subprocess, ``runs_per_device`` at a time per device.

    Each start and end is also a line of its own (with the time, and how many runs have ended), so
    that a queue whose output goes to a file, where the progress bar is off, still shows where it is."""
    devices = devices or local_devices()
    todo = unfinished(runs, out_dir)
    queues = assign(todo, devices, runs_per_device)
    procs: dict[int, tuple[subprocess.Popen, RunSpec]] = {}
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), desc="runs", unit="run", disable=None)
    failures = []
    ended = len(runs) - len(todo)

    def say(what: str) -> None:
        tqdm.write(f"{time.strftime('%H:%M:%S')} [{ended}/{len(runs)} ended] {what}")

    while any(queues) or procs:
        for slot, queue in enumerate(queues):
            if slot not in procs and queue:
                spec = queue.pop(0)
                device = devices[slot // runs_per_device]
                procs[slot] = (_spawn(spec, out_dir, device, runs_per_device), spec)
                bar.set_postfix_str(", ".join(s.name for _, s in procs.values()))
                say(f"start {spec.name} on device {device}")
        time.sleep(0.5)
        for slot in list(procs):
            proc, spec = procs[slot]
            if proc.poll() is None:
                continue
            del procs[slot]
            bar.update(1)
            ended += 1
            if proc.returncode != 0:
                failures.append(f"{spec.name} ({exit_reason(out_dir / spec.name, proc.returncode)})")
                say(f"failed {failures[-1]}")
            else:
                say(f"end {spec.name}")
                if on_finish is not None:
                    on_finish(spec, out_dir / spec.name)
    bar.close()
    if failures:
        raise RunsFailed("runs failed: " + "; ".join(failures))


def _spawn(spec: RunSpec, out_dir: Path, device: str, runs_per_device: int = 1) -> subprocess.Popen:
    env = child_env(dict(os.environ), device, 1.0 / runs_per_device)
    where = f"device {device} (CUDA_VISIBLE_DEVICES={env.get('CUDA_VISIBLE_DEVICES', '')})"
    return start_run(out_dir / spec.name, spec, env, where)


def run_with_results(
    runs: list[RunSpec],
    out_dir: Path,
    store: ResultStore | None = None,
    on_change: Callable[[dict[str, RunResult]], None] | None = None,
    runs_per_device: int = 1,
    cluster: Cluster | None = None,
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
        if cluster is not None:
            failures = run_cluster(unfinished(todo, out_dir), out_dir, cluster, on_finish=on_finish)
            if failures:
                raise RunsFailed("runs failed: " + "; ".join(failures))
        else:
            run_local(todo, out_dir, runs_per_device, on_finish=on_finish)
    finally:
        if on_change is not None:
            on_change(rows)  # also when some runs failed: the finished ones are kept
    return rows
