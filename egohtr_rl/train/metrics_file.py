"""A run's ``metrics.csv`` (one row per evaluation) and its ``curve.png``: read by the queues and
results tables without the training stack."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from egohtr_rl.atomic import write_csv
from egohtr_rl.plots import pyplot, save_figure

CSV_FIELDS = (
    "env_steps",
    "wall_s",
    "steps_per_s",
    "interval_steps_per_s",
    "success_rate",
    "success_noise_free",
    "success_rate_all_bins",
    "body_pos_error_mm",
    "contact_agreement_pct",
    "mean_episode_fraction",
    "mean_end_frame",
    "noise_free_end_frame",
    "episode_reward",
    "episode_length",
    "nonfinite_per_step",  # the fraction of env steps whose physics blew up (each ends its episode)
    "solver_cap_per_step",  # Warp only: the fraction of env steps whose solver stopped at its iteration cap
)


def write_curve(run_dir: Path) -> Path | None:
    """curve.png: success rate and body-position error against env steps (top) and wall-clock (bottom)."""
    steps, wall_s, sr, sr_bins, body_mm = metric_columns(
        run_dir, "env_steps", "wall_s", "success_rate", "success_rate_all_bins", "body_pos_error_mm"
    )
    if not len(steps):
        return None
    plt = pyplot()

    fig, ax = plt.subplots(2, 2, figsize=(10, 6.5))
    for row, (x, label) in enumerate(((steps, "env steps"), (wall_s / 60, "training wall-clock (min)"))):
        ax[row, 0].plot(x, 100 * sr, "o-", label="from the first frame")
        ax[row, 0].plot(x, 100 * sr_bins, "s--", label="from every bin")
        ax[row, 0].set_ylabel("success rate (%)")
        ax[row, 0].set_ylim(-2, 102)
        ax[row, 0].legend()
        ax[row, 1].plot(x, body_mm, "o-")
        ax[row, 1].set_ylabel("body position error (mm)")
        for a in ax[row]:
            a.set_xlabel(label)
            a.grid(alpha=0.3)
    fig.suptitle(run_dir.name)
    return save_figure(fig, run_dir / "curve.png")


def metric_columns(run_dir: Path, *keys: str) -> list[np.ndarray]:
    """Columns of ``metrics.csv`` as float arrays (NaN where a row has no value; empty without a file)."""
    rows = read_metrics(run_dir)
    return [np.array([float(r[k]) if r.get(k) not in (None, "") else np.nan for r in rows]) for k in keys]


def read_metrics(run_dir: Path) -> list[dict]:
    path = run_dir / "metrics.csv"
    if not path.is_file():
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def append_metrics(run_dir: Path, row: dict) -> None:
    """Add ``row`` to ``metrics.csv``, dropping rows at or past its ``env_steps``: a run killed between
    writing a row and its checkpoint redoes those steps when it resumes, and the curve keeps one row each."""
    earlier = [r for r in read_metrics(run_dir) if float(r["env_steps"]) < float(row["env_steps"])]
    write_csv(run_dir / "metrics.csv", CSV_FIELDS, earlier + [row], extrasaction="ignore")
