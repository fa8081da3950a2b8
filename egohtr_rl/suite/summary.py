"""Per-task results of a queue of runs: results.json / .csv / .md and sr_curves.png, written together,
from the runs' ``runner.results.RunResult`` rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egohtr_rl.atomic import atomic_paths, write_csv, write_json
from egohtr_rl.plots import pyplot, save_figure
from egohtr_rl.runner.results import RunResult
from egohtr_rl.runner.spec import RunSpec

SUMMARY_FILES = ("results.json", "results.csv", "results.md", "sr_curves.png")
FIELDS = (
    "task",
    "terrain",
    "clip_s",
    "success_rate",
    "bin_success_rate",
    "env_steps_to_sr50",
    "wall_s_to_sr50",
    "best_success_rate",
    "env_steps_to_best",
    "wall_s_to_best",
    "body_pos_error_mm",
    "contact_agreement_pct",
    "env_steps",
    "wall_s",
    "device",
    "node",
)


def _pct(v) -> str:
    return "–" if v is None else f"{100 * v:.0f}"


def _steps(v) -> str:
    return "never" if v is None else f"{v / 1e6:.1f} M"


def _minutes(v) -> str:
    return "never" if v is None else f"{v / 60:.1f}"


def markdown_table(rows: list[RunResult]) -> str:
    lines = [
        "| task | terrain | clip (s) | SR (%) | SR per bin (%) | to SR 50 % (env steps / min) | best SR (%) at (env "
        "steps / min) "
        "| body error (mm) | contact agreement (%) | device | node |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        bins = " ".join(_pct(b) for b in r.bin_success_rate)
        lines.append(
            f"| {r.task} | {r.terrain} | {r.clip_s} | {_pct(r.success_rate)} | {bins} "
            f"| {_steps(r.env_steps_to_sr50)} / {_minutes(r.wall_s_to_sr50)} "
            f"| {_pct(r.best_success_rate)} at {_steps(r.env_steps_to_best)} / {_minutes(r.wall_s_to_best)} "
            f"| {r.body_pos_error_mm:.0f} | {r.contact_agreement_pct:.0f} | {r.device} | {r.node or '–'} |"
        )
    return "\n".join(lines) + "\n"


def plot_curves(rows: list[RunResult], path: Path) -> Path:
    """sr_curves.png: one success-rate curve per task, against env steps and training wall-clock."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for r in rows:
        sr = 100 * np.array(r.curve_success_rate)
        ax[0].plot(np.array(r.curve_env_steps) / 1e6, sr, "o-", ms=3, label=r.task)
        ax[1].plot(np.array(r.curve_wall_s) / 60, sr, "o-", ms=3, label=r.task)
    for a, label in zip(ax, ("env steps (M)", "training wall-clock (min)")):
        a.set_xlabel(label)
        a.axhline(50, color="grey", lw=0.8, ls=":")
        a.grid(alpha=0.3)
    ax[0].set_ylabel("success rate, whole clip (%)")
    ax[0].set_ylim(-2, 102)
    ax[1].legend(fontsize=8)
    return save_figure(fig, path)


def write_summary(out_dir: Path, runs: list[RunSpec], rows: dict[str, RunResult]) -> list[Path]:
    """The table of the runs that have a row (``rows``: run name -> row), in queue order; the others
    are listed as pending."""
    done = [rows[r.name] for r in runs if r.name in rows]
    pending = [r.arm for r in runs if r.name not in rows]
    paths = [out_dir / n for n in SUMMARY_FILES]
    with atomic_paths(*paths) as (json_tmp, csv_tmp, md_tmp, png_tmp):
        write_json(json_tmp, {"tasks": [r.to_dict() for r in done], "pending": pending})
        csv_rows = [r.to_dict() | {"bin_success_rate": " ".join(f"{b:.3f}" for b in r.bin_success_rate)} for r in done]
        write_csv(csv_tmp, FIELDS, csv_rows, extrasaction="ignore")
        text = markdown_table(done) + (f"\nPending: {', '.join(pending)}\n" if pending else "")
        md_tmp.write_text(text)
        plot_curves(done, png_tmp)
    return paths
