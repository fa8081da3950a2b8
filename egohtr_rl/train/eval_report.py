"""What an evaluation leaves in a run directory: eval.json, the per-bin table and its bar plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egohtr_rl.atomic import atomic_paths, write_csv, write_json
from egohtr_rl.plots import pyplot, save_figure
from egohtr_rl.train.evaluate import bin_table

BIN_FIELDS = ("bin", "start_s", "success_rate", "mean_end_frame")


def scalars(result: dict) -> dict:
    """The scalar entries of an evaluation result, as floats."""
    return {k: float(v) for k, v in result.items() if np.ndim(v) == 0}


def write_eval_outputs(
    run_dir: Path, result: dict, frame_bins: np.ndarray, fps: float, extra: dict | None = None
) -> dict:
    """eval.json (scalars, ``extra`` and the per-bin rows), eval_bins.csv and eval_bins.png, written together."""
    rows = bin_table(result, frame_bins, fps)
    out = {**scalars(result), **(extra or {}), "bins": rows}
    with atomic_paths(run_dir / "eval.json", run_dir / "eval_bins.csv", run_dir / "eval_bins.png") as (
        json_tmp,
        csv_tmp,
        png_tmp,
    ):
        write_json(json_tmp, out)
        write_csv(csv_tmp, BIN_FIELDS, rows)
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
