"""What an evaluation leaves in a run directory: eval.json (with each episode's end and cause), the
per-bin table and its bar plot, and eval_steps.csv (the noise-free episode step by step: its feet
against their footholds and what each reward term paid)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egohtr_rl.atomic import atomic_paths, write_csv, write_json
from egohtr_rl.plots import pyplot, save_figure
from egohtr_rl.train.evaluate import EvalLayout, bin_table, episode_table, step_table, termination_counts

BIN_FIELDS = ("bin", "start_s", "success_rate", "mean_end_frame")


def scalars(result: dict) -> dict:
    """The scalar entries of an evaluation result, as floats."""
    return {k: float(v) for k, v in result.items() if np.ndim(v) == 0}


def write_eval_outputs(
    run_dir: Path,
    result: dict,
    frame_bins: np.ndarray,
    fps: float,
    layout: EvalLayout,
    extra: dict | None = None,
) -> dict:
    """eval.json (scalars, ``extra``, what ended the first-frame episodes, the per-bin rows and every
    episode's row), eval_bins.csv, eval_bins.png and eval_steps.csv, written together."""
    rows = bin_table(result, frame_bins, fps)
    episodes = episode_table(result, layout.terminations)
    out = {**scalars(result), **(extra or {}), "terminations_first_frame": termination_counts(episodes)}
    out |= {"bins": rows, "episodes": episodes}
    steps = step_table(result, layout)
    paths = [run_dir / n for n in ("eval.json", "eval_bins.csv", "eval_bins.png", "eval_steps.csv")]
    with atomic_paths(*paths) as (json_tmp, csv_tmp, png_tmp, steps_tmp):
        write_json(json_tmp, out)
        write_csv(csv_tmp, BIN_FIELDS, rows)
        write_csv(steps_tmp, tuple(steps[0]) if steps else ("step", "frame"), steps)
        num_bins = int(np.max(frame_bins)) + 1
        plot_bins(rows, png_tmp, f"{run_dir.name}: success per start bin", num_bins)
    return out


def bins_note(scored: int, num_bins: int) -> str:
    """What the plot says when some bins have no bar."""
    if scored == num_bins:
        return f"all {num_bins} bins scored"
    return f"{scored} of {num_bins} bins scored: no episode started in the others (raise eval --envs / ppo.eval_envs)"


def plot_bins(rows: list[dict], path: Path, title: str, num_bins: int | None = None) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(6.5, 0.45 * len(rows) + 2), 3.4))
    bars = ax.bar(
        [r["start_s"] for r in rows], [100 * r["success_rate"] for r in rows], width=0.8, align="edge", color="tab:blue"
    )
    ax.bar_label(bars, fmt="%.0f", fontsize=7)  # a bar at 0 % stays readable
    ax.set_xlabel("start time in the clip (s)")
    ax.set_ylabel("success to the clip's end (%)")
    ax.set_ylim(0, 102)
    ax.grid(axis="y", alpha=0.3)
    note = bins_note(len(rows), num_bins if num_bins is not None else len(rows))
    ax.set_title(f"{title}\n{note}", fontsize=8, wrap=True)
    return save_figure(fig, path)
