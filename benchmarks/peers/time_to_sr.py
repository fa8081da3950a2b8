#!/usr/bin/env python3
"""What one training of benchmarks/peers/mjlab_gpu.sh came to: its speed, its peak GPU memory and the
wall-clock from launch to SR >= 0.8 over noisy episodes from the clip's first frame (issue 55).

    python benchmarks/peers/time_to_sr.py mjlab JOB --mjlab-src SITE [--trials 128] [--json OUT]
    python benchmarks/peers/time_to_sr.py ours JOB [--json OUT]
    python benchmarks/peers/time_to_sr.py table A.json B.json ...   # the rows of docs/results/peers/mjlab.md
    python benchmarks/peers/time_to_sr.py plot A.json B.json ... --out sr_vs_wall.png   # SR against
        # the wall-clock since launch and against env steps, the 0.8 line and each first point above it

JOB is a job folder as ``peer-JOB.tar`` holds it (``mjlab_4096/``, ``ours_4096/``; ``peer.tar`` before
MODE=both came), with mjlab's ``snapshots-K.tar`` unpacked into ``JOB/snapshots``. For mjlab, each ONNX
snapshot (the export its runner writes with every checkpoint, copied aside with the seconds since
launch) is replayed here in plain MuJoCo by ``mjlab_eval.evaluate``: ``--trials`` noisy episodes with
this project's reset noise and failure conditions; its env steps are those mjlab's log gives at the
checkpoint's iteration. For ours, the points are the run's own evaluations (the same reset noise and
failure conditions, MJX-Warp), at (run start - launch) + their training wall-clock. Speed: env steps
over each one's own log (mjlab's "Steps per second" per iteration, our ``interval_steps_per_s`` per
evaluation interval), the median over the second half of training, and all env steps over the wall-clock
from launch to the last point. Peak memory: the highest ``memory.used`` sample less the one taken before
launch.
"""

from __future__ import annotations

import argparse
import csv
import json
import multiprocessing
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime
from pathlib import Path

HERE = Path(__file__).resolve().parent
THRESHOLD = 0.8


class JobError(ValueError):
    """A job folder without what the report needs, naming the file."""


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise JobError(f"{path}: missing (unpack peer-JOB.tar of the call that sent the job)") from None
    except ValueError as err:
        raise JobError(f"{path}: not JSON ({err})") from None


def peak_memory_mib(job: Path) -> float | None:
    """The highest ``memory.used`` sample less the first (taken before launch); None without samples."""
    path = job / "gpu_mem.csv"
    if not path.is_file():
        raise JobError(f"{path}: missing (the memory samples of the call)")
    values = []
    for line in path.read_text().splitlines():
        try:
            values.append(float(line.strip()))
        except ValueError:
            continue
    return max(values[1:]) - values[0] if len(values) > 1 else None


def first_reaching(points: list[dict], threshold: float = THRESHOLD) -> dict | None:
    """The first point (in launch order) whose SR is at least ``threshold``: the runner's own
    ``first_reaching`` over a window of one evaluation."""
    from egohtr_rl.runner.curves import first_reaching as first_index

    ordered = sorted(points, key=lambda p: p["elapsed_s"])
    i = first_index([p["success_rate"] for p in ordered], threshold, window=1)
    return None if i is None else ordered[i]


def _second_half_median(rates: list[float]) -> float:
    return statistics.median(rates[len(rates) // 2 :]) if rates else 0.0


def _evaluate_one(job: tuple) -> dict:
    """One snapshot through ``mjlab_eval.evaluate`` (a worker process's task)."""
    sys.path.insert(0, str(HERE))
    import mjlab_eval  # benchmarks/peers/mjlab_eval.py

    return mjlab_eval.evaluate(*job)


def _mjlab_points(
    job: Path, rows: list[dict], mjlab_src: Path, trials: int, seed: int, task: Path, workers: int
) -> list[dict]:
    sys.path.insert(0, str(HERE))
    import mjlab as peer  # benchmarks/peers/mjlab.py

    index = job / "snapshots" / "index.csv"
    if not index.is_file():
        raise JobError(f"{index}: missing (unpack the call's snapshots-K.tar into {job / 'snapshots'})")
    snaps = list(csv.DictReader(index.open()))
    motion = job / "motion.npz"
    if not motion.is_file():
        peer.write_motion(task, motion)
    onnx = [job / "snapshots" / s["file"] for s in snaps]
    for path in onnx:
        if not path.is_file():
            raise JobError(f"{path}: listed in {index} but missing (unpack every snapshots-K.tar)")
    jobs = [(path, motion, mjlab_src, trials, seed, task) for path in onnx]
    if workers > 1:  # spawned, not forked: a fork of a process whose JAX or XLA threads run can hang
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            results = list(pool.map(_evaluate_one, jobs))
    else:
        results = [_evaluate_one(j) for j in jobs]
    points = []
    for snap, out in zip(snaps, results):
        it = int(snap["iteration"]) if snap["iteration"] else rows[-1]["iteration"]
        done = [r for r in rows if r["iteration"] <= it and "env_steps" in r]
        points.append(
            {
                "elapsed_s": float(snap["elapsed_s"]),
                "iteration": it,
                "env_steps": done[-1]["env_steps"] if done else 0.0,
                "success_rate": out["success_rate"],
                "body_pos_error_mm": out["body_pos_error_mm"],
                "trials": out["trials"],
            }
        )
    return points


def _summary(system: str, job: Path, launch: dict, points: list[dict], env_steps: float, rates: list[float]) -> dict:
    """A training's figures (the module's docstring says which) from its points and its own speed log."""
    reached = first_reaching(points)
    final = max(points, key=lambda p: p["elapsed_s"]) if points else None
    wall = final["elapsed_s"] if final else 0.0
    return {
        "system": system,
        "envs": launch.get("envs"),
        "steps_budget": launch.get("steps_budget"),
        "gpu": launch.get("gpu", "?"),
        "command": launch.get("command", ""),
        "env_steps": env_steps,
        "env_steps_per_s_median_2nd_half": _second_half_median(rates),
        "env_steps_per_s_from_launch": env_steps / wall if wall else 0.0,
        "peak_gpu_memory_mib": peak_memory_mib(job),
        "wall_s_to_sr80": reached["elapsed_s"] if reached else None,
        "env_steps_to_sr80": reached["env_steps"] if reached else None,
        "final": final,
        "points": points,
    }


def mjlab_job(job: Path, mjlab_src: Path, trials: int, seed: int, task: Path, workers: int) -> dict:
    rows = _read_json(job / "rows.json")
    launch = _read_json(job / "launch.json")
    points = _mjlab_points(job, rows, mjlab_src, trials, seed, task, workers)
    rates = [r["steps_per_s"] for r in rows if "steps_per_s" in r]
    return _summary("mjlab", job, launch, points, rows[-1].get("env_steps", 0.0) if rows else 0.0, rates)


def ours_job(job: Path) -> dict:
    from egohtr_rl.train.metrics_file import read_metrics

    launch = _read_json(job / "launch.json")
    run = job / "run"
    config = _read_json(run / "config.json")
    segments = config.get("segments") or []
    if not segments or "started_utc" not in segments[0]:
        raise JobError(f"{run / 'config.json'}: segments[0].started_utc missing (a run of this project's train)")
    launched = datetime.fromisoformat(launch["launched_utc"]).timestamp()
    launch_s = job / "launch_s"
    if launch_s.is_file():
        launched = float(launch_s.read_text().strip())
    offset = datetime.fromisoformat(segments[0]["started_utc"]).timestamp() - launched
    rows = read_metrics(run)
    if not rows:
        raise JobError(f"{run / 'metrics.csv'}: no evaluation rows")
    points = [
        {
            "elapsed_s": offset + float(r["wall_s"]),
            "env_steps": float(r["env_steps"]),
            "success_rate": float(r["success_rate"]),
            "body_pos_error_mm": float(r["body_pos_error_mm"]) if r.get("body_pos_error_mm") else None,
        }
        for r in rows
    ]
    rates = [float(r["interval_steps_per_s"]) for r in rows if float(r.get("interval_steps_per_s") or 0) > 0]
    return _summary("egohtr-rl", job, launch, points, points[-1]["env_steps"], rates)


def _m(x: float | None) -> str:
    return "not reached" if x is None else f"{x / 1e6:.1f} M"


def table(results: list[dict]) -> str:
    head = (
        "| system | envs | GPU | env steps/s (median, 2nd half) | env steps/s from launch | peak GPU memory (MiB) "
        "| wall-clock to SR ≥ 0.8 (s) | env steps then | env steps trained | last SR | last body error (mm) |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in results:
        envs = f"{r['envs']:,}" if isinstance(r.get("envs"), int) else "?"
        final = r["final"] or {}
        wall = r["wall_s_to_sr80"]
        err = final.get("body_pos_error_mm")
        lines.append(
            f"| {r['system']} | {envs} | {r['gpu'].split(',')[0]} | {r['env_steps_per_s_median_2nd_half'] / 1e3:.0f} k "
            f"| {r['env_steps_per_s_from_launch'] / 1e3:.0f} k | {r['peak_gpu_memory_mib'] or 0:.0f} "
            f"| {'not reached' if wall is None else f'{wall:.0f}'} | {_m(r['env_steps_to_sr80'])} "
            f"| {_m(r['env_steps'])} | {final.get('success_rate', 0):.3f} | {'' if err is None else f'{err:.0f}'} |"
        )
    return "\n".join(lines)


def line_styles(results: list[dict]) -> list[dict]:
    """Matplotlib line options per training: a colour per system (in order of appearance), a line
    style per env count (smallest first)."""
    systems = list(dict.fromkeys(r["system"] for r in results))
    env_counts = sorted({r.get("envs") or 0 for r in results})
    return [
        dict(
            color=f"C{systems.index(r['system'])}",
            ls=("-", "--", "-.")[env_counts.index(r.get("envs") or 0) % 3],
            marker="o",
            ms=3,
        )
        for r in results
    ]


def plot(results: list[dict], out: Path) -> Path:
    """SR against the wall-clock since launch (left) and against env steps (right), one line per
    training (a colour per system, a line style per env count), the SR 0.8 threshold and each
    training's first point at or above it marked."""
    from egohtr_rl.plots import pyplot, save_figure

    plt = pyplot()
    fig, (by_time, by_steps) = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for r, style in zip(results, line_styles(results)):
        points = sorted(r["points"], key=lambda p: p["elapsed_s"])
        label = f"{r['system']}, {r['envs']:,} envs" if isinstance(r.get("envs"), int) else r["system"]
        sr = [p["success_rate"] for p in points]
        by_time.plot([p["elapsed_s"] for p in points], sr, label=label, **style)
        by_steps.plot([p["env_steps"] / 1e6 for p in points], sr, **style)
        if r.get("wall_s_to_sr80") is not None:
            by_time.axvline(r["wall_s_to_sr80"], color=style["color"], ls=":", lw=1)
            by_steps.axvline(r["env_steps_to_sr80"] / 1e6, color=style["color"], ls=":", lw=1)
    for ax in (by_time, by_steps):
        ax.axhline(THRESHOLD, color="grey", ls="--", lw=1)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    by_time.set_xlabel("wall-clock since launch (s)")
    by_steps.set_xlabel("env steps (M)")
    by_time.set_ylabel("SR, noisy episodes from the first frame")
    gpus = sorted({r.get("gpu", "?").split(",")[0] for r in results})
    by_time.set_title(f"time to SR >= {THRESHOLD} ({', '.join(gpus)})", fontsize=10)
    by_steps.set_title("the same points against env steps", fontsize=10)
    by_time.legend(loc="lower right", fontsize=8)
    return save_figure(fig, out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("mjlab")
    p.add_argument("job", type=Path)
    p.add_argument("--mjlab-src", type=Path, required=True, help="the unpacked mjlab wheel or pack's site")
    p.add_argument("--trials", type=int, default=128)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--task", type=Path, default=HERE.parent.parent / "tasks" / "flat_cmu_01_01.toml")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", type=Path, default=None)
    p = sub.add_parser("ours")
    p.add_argument("job", type=Path)
    p.add_argument("--json", type=Path, default=None)
    p = sub.add_parser("peak", help="a job's peak GPU memory.used above the card's idle figure (the call prints it)")
    p.add_argument("job", type=Path)
    p = sub.add_parser("table")
    p.add_argument("results", type=Path, nargs="+")
    p = sub.add_parser("plot")
    p.add_argument("results", type=Path, nargs="+")
    p.add_argument("--out", type=Path, required=True, help="the figure (.png)")
    args = parser.parse_args(argv)
    from egohtr_rl.atomic import write_json
    from egohtr_rl.errors import InputError

    try:
        if args.what == "peak":
            peak = peak_memory_mib(args.job)
            print("peak GPU memory.used above idle:", "no samples" if peak is None else f"{peak:.0f} MiB")
            return 0
        if args.what == "table":
            print(table([_read_json(path) for path in args.results]))
            return 0
        if args.what == "plot":
            print(plot([_read_json(path) for path in args.results], args.out))
            return 0
        if args.what == "mjlab":
            out = mjlab_job(args.job, args.mjlab_src, args.trials, args.seed, args.task, args.workers)
        else:
            out = ours_job(args.job)
    except (JobError, InputError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(table([out]))
    for point in out["points"]:
        print(f"  {point['elapsed_s']:7.1f} s  {point['env_steps'] / 1e6:7.1f} M  SR {point['success_rate']:.3f}")
    if args.json is not None:
        write_json(args.json, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
