"""Collect a sweep's runs into results.csv / results.json, the paper-style plots and a Markdown table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from egohtr_rl.atomic import atomic_open, write_csv, write_json
from egohtr_rl.plots import pyplot, save_figure
from egohtr_rl.runner.curves import conv_steps, max_sr, summarize
from egohtr_rl.runner.spec import RunSpec
from egohtr_rl.train.run import metric_columns


def run_result(run_dir: Path, spec: RunSpec) -> dict:
    steps, sr = metric_columns(run_dir, "env_steps", "success_rate")
    final = json.loads((run_dir / "eval.json").read_text()) if (run_dir / "eval.json").is_file() else {}
    return {
        "arm": spec.arm, "seed": spec.seed, "sigma_m": spec.noise_sigma_m, "noise": spec.noise_kind,
        "max_sr": max_sr(sr), "conv_steps": conv_steps(steps, sr), "final_sr": final.get("success_rate"),
        "final_sr_clean": final.get("success_rate_clean"), "env_steps": final.get("env_steps"), "wall_s": final.get("wall_s"),
        "device": final.get("device"), "curve_steps": steps.tolist(), "curve_sr": sr.tolist(),
    }  # fmt: skip


def aggregate(results: list[dict]) -> list[dict]:
    arms = []
    for arm in dict.fromkeys(r["arm"] for r in results):
        rs = [r for r in results if r["arm"] == arm]
        arms.append(
            {
                "arm": arm, "sigma_m": rs[0]["sigma_m"], "seeds": len(rs),
                "max_sr": summarize([r["max_sr"] for r in rs]), "conv_steps": summarize([r["conv_steps"] for r in rs]),
                "final_sr_clean": summarize([r["final_sr_clean"] for r in rs]),
            }
        )  # fmt: skip
    return arms


def _fmt(s: dict, scale: float = 1.0, unit: str = "") -> str:
    if s["mean"] is None:
        return f"never ({s['of']} runs)"
    text = f"{s['mean'] * scale:.2f} ± {s['std'] * scale:.2f}{unit}"
    return text if s["n"] == s["of"] else f"{text} ({s['n']}/{s['of']} reached)"


def markdown_table(arms: list[dict], title: str) -> str:
    lines = [f"| {title} | seeds | Max SR (%) | Conv (env steps, SR ≥ 50 %) | final SR vs clean reference (%) |", "|---|---|---|---|---|"]
    for a in arms:
        lines.append(f"| {a['arm']} | {a['seeds']} | {_fmt(a['max_sr'], 100)} | {_fmt(a['conv_steps'], 1e-6, ' M')} | {_fmt(a['final_sr_clean'], 100)} |")
    return "\n".join(lines) + "\n"


def write_results(out_dir: Path, results: list[dict], title: str) -> list[Path]:
    plt = pyplot()

    device = ", ".join(sorted({str(r.get("device")) for r in results})) or "none"
    arms = aggregate(results)
    write_json(out_dir / "results.json", {"device": device, "runs": results, "arms": arms})
    fields = ["arm", "seed", "sigma_m", "noise", "max_sr", "conv_steps", "final_sr", "final_sr_clean", "env_steps", "wall_s", "device"]
    write_csv(out_dir / "results.csv", fields, results, extrasaction="ignore")
    table = markdown_table(arms, title)
    with atomic_open(out_dir / "results.md", "w") as f:
        f.write(table + f"\nDevice: {device}\n")
    fig, ax = plt.subplots(figsize=(6, 4))
    for arm in arms:
        rs = [r for r in results if r["arm"] == arm["arm"]]
        for r in rs:
            ax.plot(np.array(r["curve_steps"]) / 1e6, 100 * np.array(r["curve_sr"]), alpha=0.35)
        if rs and all(len(r["curve_sr"]) == len(rs[0]["curve_sr"]) for r in rs):
            ax.plot(np.array(rs[0]["curve_steps"]) / 1e6, 100 * np.mean([r["curve_sr"] for r in rs], axis=0), lw=2.5, label=arm["arm"])
    ax.set_xlabel("env steps (M)")
    ax.set_ylabel("success rate (%)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(fig, out_dir / "sr_curves.png")
    paths = [out_dir / n for n in ("results.json", "results.csv", "results.md", "sr_curves.png")]
    if len({a["sigma_m"] for a in arms}) > 1:
        fig, ax = plt.subplots(figsize=(5, 3.5))
        sig = [a["sigma_m"] for a in arms]
        for key, label in (("max_sr", "Max SR (noisy reference)"), ("final_sr_clean", "final SR (clean reference)")):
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

