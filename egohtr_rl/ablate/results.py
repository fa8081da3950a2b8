"""A sweep's rows (``runner.results.RunResult``) as results.csv / results.json, the paper-style plots
and a Markdown table, with mean ± std over seeds per arm."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egohtr_rl.ablate.sweeps import sigma_of
from egohtr_rl.atomic import atomic_open, write_csv, write_json
from egohtr_rl.plots import pyplot, save_figure
from egohtr_rl.runner.curves import mean_std_text, summarize
from egohtr_rl.runner.results import RunResult

CSV_FIELDS = (
    "run",
    "arm",
    "seed",
    "sigma_m",
    "best_success_rate",
    "env_steps_to_sr50",
    "success_rate",
    "success_rate_task_reference",
    "env_steps",
    "wall_s",
    "device",
    "node",
)
# per arm, mean ± std over its seeds
SUMMARIZED = ("best_success_rate", "env_steps_to_sr50", "success_rate_task_reference")


def aggregate(results: list[RunResult]) -> list[dict]:
    arms = []
    for arm in dict.fromkeys(r.arm for r in results):
        rs = [r for r in results if r.arm == arm]
        arms.append(
            {"arm": arm, "sigma_m": sigma_of(rs[0].reference_origin), "seeds": len(rs)}
            | {key: summarize([getattr(r, key) for r in rs]) for key in SUMMARIZED}
        )
    return arms


def _fmt(s: dict, scale: float = 1.0, unit: str = "") -> str:
    if s["mean"] is None:
        return f"never ({s['of']} run{'s' * (s['of'] != 1)})"
    text = mean_std_text(s["mean"] * scale, None if s["std"] is None else s["std"] * scale, 2) + unit
    return text if s["n"] == s["of"] else f"{text} ({s['n']}/{s['of']} reached)"


def markdown_table(arms: list[dict], title: str) -> str:
    lines = [
        f"| {title} | seeds | Max SR (%) | Conv (env steps, SR ≥ 50 %) | final SR vs clean reference (%) |",
        "|---|---|---|---|---|",
    ]
    for a in arms:
        lines.append(
            f"| {a['arm']} | {a['seeds']} | {_fmt(a['best_success_rate'], 100)} | "
            f"{_fmt(a['env_steps_to_sr50'], 1e-6, ' M')} "
            f"| {_fmt(a['success_rate_task_reference'], 100)} |"
        )
    return "\n".join(lines) + "\n"


def write_results(out_dir: Path, results: list[RunResult], title: str) -> list[Path]:
    plt = pyplot()

    device = ", ".join(sorted({str(r.device) for r in results})) or "none"
    arms = aggregate(results)
    write_json(out_dir / "results.json", {"device": device, "runs": [r.to_dict() for r in results], "arms": arms})
    rows = [r.to_dict() | {"sigma_m": sigma_of(r.reference_origin)} for r in results]
    write_csv(out_dir / "results.csv", CSV_FIELDS, rows, extrasaction="ignore")
    table = markdown_table(arms, title)
    with atomic_open(out_dir / "results.md", "w") as f:
        f.write(table + f"\nDevice: {device}\n")
    fig, ax = plt.subplots(figsize=(6, 4))
    for arm in arms:
        rs = [r for r in results if r.arm == arm["arm"]]
        for r in rs:
            ax.plot(np.array(r.curve_env_steps) / 1e6, 100 * np.array(r.curve_success_rate), alpha=0.35)
        if rs and all(len(r.curve_success_rate) == len(rs[0].curve_success_rate) for r in rs):
            mean_sr = 100 * np.mean([r.curve_success_rate for r in rs], axis=0)
            ax.plot(np.array(rs[0].curve_env_steps) / 1e6, mean_sr, lw=2.5, label=arm["arm"])
    ax.set_xlabel("env steps (M)")
    ax.set_ylabel("success rate (%)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(fig, out_dir / "sr_curves.png")
    paths = [out_dir / n for n in ("results.json", "results.csv", "results.md", "sr_curves.png")]
    if len({a["sigma_m"] for a in arms}) > 1:
        fig, ax = plt.subplots(figsize=(5, 3.5))
        sig = [a["sigma_m"] for a in arms]
        for key, label in (
            ("best_success_rate", "Max SR (noisy reference)"),
            ("success_rate_task_reference", "final SR (clean reference)"),
        ):
            m = [100 * (a[key]["mean"] or 0) for a in arms]
            s = [100 * (a[key]["std"] or 0) for a in arms]
            ax.errorbar(sig, m, yerr=s, marker="o", capsize=3, label=label)
        ax.set_xlabel("root-position noise σ (m)")
        ax.set_ylabel("success rate (%)")
        ax.set_ylim(-2, 102)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        save_figure(fig, out_dir / "sr_vs_sigma.png")
        paths.append(out_dir / "sr_vs_sigma.png")
    return paths
