"""What an evaluation leaves in a run directory: eval.json (with each episode's end and cause), the
per-bin table and its bar plot, where in the reference's support phases the first-frame episodes
ended (eval_ends.png), and eval_steps.csv (the noise-free episode step by step: its feet against
their footholds and what each reward term paid)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.ticker import MaxNLocator

from egohtr_rl.atomic import atomic_paths, write_csv, write_json
from egohtr_rl.envs.tracking import TrackingEnv
from egohtr_rl.motion.phases import SupportPhase, phase_at, support_phases
from egohtr_rl.plots import pyplot, save_figure
from egohtr_rl.train.evaluate import bin_table, episode_table, eval_layout, step_table, termination_counts

BIN_FIELDS = ("bin", "start_s", "success_rate", "mean_end_frame")


def scalars(result: dict) -> dict:
    """The scalar entries of an evaluation result, as floats."""
    return {k: float(v) for k, v in result.items() if np.ndim(v) == 0}


def write_eval_outputs(run_dir: Path, result: dict, env: TrackingEnv, extra: dict | None = None) -> dict:
    """eval.json (scalars, ``extra``, what ended the first-frame episodes and in which support phase of
    ``env``'s reference, the per-bin rows and every episode's row), eval_bins.csv, eval_bins.png,
    eval_ends.png and eval_steps.csv, written together, for an evaluation ``result`` of ``env``."""
    frame_bins, fps, layout = np.asarray(env.frame_bins), 1.0 / env.dt_s, eval_layout(env)
    rows = bin_table(result, frame_bins, fps)
    episodes = episode_table(result, layout.terminations)
    phases = support_phases(np.asarray(env.ref.contact))
    by_phase = ends_by_phase(episodes, phases)
    out = {**scalars(result), **(extra or {}), "terminations_first_frame": termination_counts(episodes)}
    out |= {"first_frame_ends_by_phase": by_phase, "bins": rows, "episodes": episodes}
    steps = step_table(result, layout)
    names = ("eval.json", "eval_bins.csv", "eval_bins.png", "eval_ends.png", "eval_steps.csv")
    with atomic_paths(*(run_dir / n for n in names)) as (json_tmp, csv_tmp, png_tmp, ends_tmp, steps_tmp):
        write_json(json_tmp, out)
        write_csv(csv_tmp, BIN_FIELDS, rows)
        write_csv(steps_tmp, tuple(steps[0]) if steps else ("step", "frame"), steps)
        num_bins = int(np.max(frame_bins)) + 1
        plot_bins(rows, png_tmp, f"{run_dir.name}: success per start bin", num_bins)
        plot_ends(episodes, phases, fps, ends_tmp, f"{run_dir.name}: where the first-frame episodes ended")
    return out


def ends_by_phase(episodes: list[dict], phases: tuple[SupportPhase, ...], group: str = "first_frame") -> list[dict]:
    """Per support phase of the reference, in order: how many of ``group``'s episodes a termination
    ended at a frame inside it, by termination (episodes that reached the clip's end are not counted)."""
    counts: dict[SupportPhase, dict[str, int]] = {p: {} for p in phases}
    for e in episodes:
        if e["group"] == group and e["termination"] is not None:
            causes = counts[phase_at(phases, e["end_frame"])]
            causes[e["termination"]] = causes.get(e["termination"], 0) + 1
    return [
        {
            "phase": p.name,
            "support": p.support,
            "start_frame": p.start_frame,
            "stop_frame": p.stop_frame,
            "ended": sum(causes.values()),
            "terminations": dict(sorted(causes.items())),
        }
        for p, causes in counts.items()
    ]


def ends_line(by_phase: list[dict]) -> str:
    """The phases where first-frame episodes ended, with their counts, in one line."""
    ended = [
        f"{r['phase']} (frames {r['start_frame']}-{r['stop_frame'] - 1}) {r['ended']}" for r in by_phase if r["ended"]
    ]
    return "first-frame episodes ended, by the reference's support phase: " + (", ".join(ended) or "none")


PHASE_COLOURS = {"flight": "0.75", "left": "tab:green", "right": "tab:purple"}  # "both": no shading


def plot_ends(episodes: list[dict], phases: tuple[SupportPhase, ...], fps: float, path: Path, title: str) -> Path:
    """A histogram over the clip's time of the first-frame episodes' early ends (one bar per 0.1 s),
    over the reference's flights (grey) and single supports (green: left, purple: right)."""
    plt = pyplot()
    first = [e for e in episodes if e["group"] == "first_frame"]
    ends_s = np.array([e["end_frame"] / fps for e in first if e["termination"] is not None])
    clip_s = phases[-1].stop_frame / fps
    fig, ax = plt.subplots(figsize=(max(6.5, 0.9 * clip_s + 2), 3.4))
    for p in phases:
        if p.support in PHASE_COLOURS:
            alpha = 0.5 if p.support == "flight" else 0.15
            ax.axvspan(p.start_frame / fps, p.stop_frame / fps, color=PHASE_COLOURS[p.support], alpha=alpha, lw=0)
            if p.support == "flight":
                ax.text(
                    (p.start_frame + p.stop_frame) / 2 / fps,
                    1.0,
                    p.name,
                    transform=ax.get_xaxis_transform(),
                    ha="center",
                    va="bottom",
                    fontsize=7,
                )
    edges = np.arange(0.0, clip_s + 0.1, 0.1)
    ax.hist(ends_s, bins=edges, color="tab:red")
    ax.set_xlim(0.0, clip_s)
    ax.set_xlabel("time in the clip (s)")
    ax.set_ylabel("first-frame episodes ended")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(axis="y", alpha=0.3)
    note = f"{len(ends_s)} of {len(first)} ended early; grey: the reference's flights, green/purple: left/right support"
    ax.set_title(f"{title}\n{note}", fontsize=8, pad=14, wrap=True)
    return save_figure(fig, path)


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
