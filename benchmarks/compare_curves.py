#!/usr/bin/env python3
"""Learning curves of several runs on shared axes, from each run's metrics.csv: SR from the first
frame, SR over the start bins, and the mean end frame of the first-frame episodes, as one PNG (for
one-variable comparisons such as docs/results/demo_fixes/). The x axis is env steps, or with
``--x wall`` the training wall-clock in minutes (compilation and evaluations included, as the
15-minute goal counts it; compare runs of one GPU type only).

    python benchmarks/compare_curves.py --out curves.png [--x wall] LABEL=RUN_DIR [LABEL=RUN_DIR ...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from egohtr_rl.plots import pyplot, save_figure
from egohtr_rl.train.metrics_file import read_metrics

X_AXES = {"steps": ("env_steps", 1e6, "env steps (M)"), "wall": ("wall_s", 60.0, "training wall-clock (min)")}
PANELS = (
    ("success_rate", "SR from the first frame"),
    ("success_rate_all_bins", "SR over the start bins"),
    ("mean_end_frame", "mean end frame, first-frame episodes"),
)


def x_values(rows: list[dict], axis: str) -> tuple[list[float], str]:
    """The x of each metrics row on ``axis`` (a key of X_AXES), and the axis label."""
    column, scale, label = X_AXES[axis]
    return [float(r[column]) / scale for r in rows], label


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", metavar="LABEL=RUN_DIR")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--max-steps", type=float, default=None, help="cut the axes at this many env steps")
    parser.add_argument("--x", choices=sorted(X_AXES), default="steps", help="env steps or training wall-clock")
    args = parser.parse_args()
    plt = pyplot()
    fig, axes = plt.subplots(1, len(PANELS), figsize=(5 * len(PANELS), 3.6))
    for spec in args.runs:
        label, _, run = spec.rpartition("=")  # a label may hold "=" ("sigma=0.05")
        if not label or not run:
            parser.error(f"expected LABEL=RUN_DIR, got {spec!r}")
        rows = read_metrics(Path(run))
        if not rows:
            parser.error(f"{run}: no metrics.csv rows (expected a run directory)")
        if args.max_steps is not None:
            rows = [r for r in rows if float(r["env_steps"]) <= args.max_steps]
        xs, x_label = x_values(rows, args.x)
        for ax, (key, title) in zip(axes, PANELS):
            ax.plot(xs, [float(r[key]) for r in rows], marker=".", label=label)
            ax.set_title(title, fontsize=10)
            ax.set_xlabel(x_label)
    axes[0].legend(fontsize=8)
    save_figure(fig, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
