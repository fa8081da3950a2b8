"""Our ablation results beside the paper's, from the committed stores (one per task, ``ROOT/TASK/runs``):
the contact-reward table (``paper_table.md`` / ``.csv``, ``contact_vs_paper.png``) and the root-noise
figure (``sr_vs_sigma_paper.png`` with the paper's two regimes, ``paper_table.md`` / ``.csv``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egohtr_rl.ablate.paper import (
    ARM_POLICIES,
    PAPER_COLLAPSE_SIGMA_M,
    PAPER_CONTACT,
    PAPER_TOLERATED_SIGMA_M,
    TASK_MOTIONS,
)
from egohtr_rl.ablate.sweeps import CONTACT_ARMS, noise_model, sigma_of
from egohtr_rl.atomic import atomic_paths, write_csv
from egohtr_rl.errors import InputError
from egohtr_rl.plots import pyplot, save_figure
from egohtr_rl.runner.curves import mean_std_text, summarize
from egohtr_rl.runner.results import RunResult, read_at
from egohtr_rl.runner.store import ResultStore

COMPARISON_FILES = ("paper_table.md", "paper_table.csv")
CONTACT_FIELDS = (
    "motion",
    "task",
    "policy",
    "seeds",
    "max_sr_pct",
    "max_sr_std_pct",
    "paper_max_sr_pct",
    "paper_max_sr_std_pct",
    "conv_1e8",
    "conv_std_1e8",
    "conv_reached",
    "paper_conv_1e8",
    "paper_conv_std_1e8",
)
NOISE_FIELDS = (
    "task",
    "sigma_m",
    "seeds",
    "env_steps",
    "max_sr_pct",
    "max_sr_std_pct",
    "clean_sr_pct",
    "clean_sr_std_pct",
    "noise",
    "source",
)


def task_rows(root: Path, option: str = "--root") -> dict[str, list[RunResult]]:
    """The stored rows of each task store below ``root`` (``root/<dir>/runs/*.json``), by task name."""
    stores = sorted(d for d in Path(root).iterdir() if (d / "runs").is_dir()) if Path(root).is_dir() else []
    by_task: dict[str, list[RunResult]] = {}
    for store in stores:
        for row in ResultStore(store).rows():
            by_task.setdefault(row.task, []).append(row)
    if not by_task:
        raise InputError(root, option, "no result store below it (expected TASK/runs/*.json, as ablate --store writes)")
    return by_task


def _stat(values: list[float | None], scale: float) -> tuple[float | None, float | None, int]:
    s = summarize(values)
    if s["mean"] is None:
        return None, None, 0
    return s["mean"] * scale, None if s["std"] is None else s["std"] * scale, s["n"]


def contact_comparison(by_task: dict[str, list[RunResult]]) -> list[dict]:
    """One row per motion of the paper and policy (pi0, pi1): ours (mean ± std over the stored seeds;
    Conv over the seeds that reached SR 50 %) beside the paper's."""
    rows = []
    for task, motion in TASK_MOTIONS.items():
        for arm, _ in CONTACT_ARMS:
            policy = ARM_POLICIES[arm]
            runs = [r for r in by_task.get(task, []) if r.arm == arm]
            sr, sr_std, _ = _stat([r.best_success_rate for r in runs], 100.0)
            conv, conv_std, reached = _stat([r.env_steps_to_sr50 for r in runs], 1e-8)
            (p_sr, p_sr_std), (p_conv, p_conv_std) = PAPER_CONTACT[motion][policy]
            rows.append(
                {
                    "motion": motion,
                    "task": task,
                    "policy": policy,
                    "seeds": len(runs),
                    "max_sr_pct": sr,
                    "max_sr_std_pct": sr_std,
                    "paper_max_sr_pct": p_sr,
                    "paper_max_sr_std_pct": p_sr_std,
                    "conv_1e8": conv,
                    "conv_std_1e8": conv_std,
                    "conv_reached": reached,
                    "paper_conv_1e8": p_conv,
                    "paper_conv_std_1e8": p_conv_std,
                }
            )
    return rows


def contact_markdown(rows: list[dict]) -> str:
    lines = [
        "| motion (our task) | policy | seeds | Max SR (%), ours | Max SR (%), paper | Conv (1e8 env steps), ours "
        "| Conv (1e8), paper |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        conv = mean_std_text(r["conv_1e8"], r["conv_std_1e8"], 2)
        if r["seeds"] and r["conv_reached"] < r["seeds"]:
            conv += f" ({r['conv_reached']}/{r['seeds']} reached)"
        lines.append(
            f"| {r['motion']} (`{r['task']}`) | π{r['policy'][-1]} | {r['seeds']} "
            f"| {mean_std_text(r['max_sr_pct'], r['max_sr_std_pct'], 1)} "
            f"| {mean_std_text(r['paper_max_sr_pct'], r['paper_max_sr_std_pct'], 1)} "
            f"| {conv} | {mean_std_text(r['paper_conv_1e8'], r['paper_conv_std_1e8'], 2)} |"
        )
    return "\n".join(lines) + "\n"


def plot_contact(rows: list[dict], path: Path) -> Path:
    """Max SR and Conv per motion: the paper's pi0 and pi1 beside ours (error bars: std over seeds)."""
    plt = pyplot()
    motions = list(dict.fromkeys(r["motion"] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    width = 0.2
    bars = (
        ("pi0", "paper", "#9ecae1"),
        ("pi0", "ours", "#3182bd"),
        ("pi1", "paper", "#fdae6b"),
        ("pi1", "ours", "#e6550d"),
    )
    for ax, (key, label) in zip(axes, (("max_sr_pct", "Max SR (%)"), ("conv_1e8", "Conv (1e8 env steps)"))):
        for k, (policy, who, colour) in enumerate(bars):
            mean_key = key if who == "ours" else f"paper_{key}"
            std_key = mean_key.replace("_pct", "_std_pct").replace("_1e8", "_std_1e8")
            picked = [next(r for r in rows if r["motion"] == m and r["policy"] == policy) for m in motions]
            means = [np.nan if r[mean_key] is None else r[mean_key] for r in picked]
            stds = [0.0 if r[std_key] is None else r[std_key] for r in picked]
            xs = np.arange(len(motions)) + (k - 1.5) * width
            ax.bar(xs, means, width, yerr=stds, capsize=2, color=colour, label=f"π{policy[-1]}, {who}")
        ax.set_xticks(np.arange(len(motions)), motions)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_ylim(0, 105)
    axes[1].legend(fontsize=8)
    return save_figure(fig, path)


def _write(root: Path, figure: str, markdown: str, fields: tuple[str, ...], rows: list[dict], plot) -> list[Path]:
    """paper_table.md, paper_table.csv and ``figure`` (drawn by ``plot(rows, path)``) in ``root``, together."""
    paths = [root / n for n in (*COMPARISON_FILES, figure)]
    with atomic_paths(*paths) as (md_tmp, csv_tmp, png_tmp):
        md_tmp.write_text(markdown)
        write_csv(csv_tmp, fields, rows)
        plot(rows, png_tmp)
    return paths


def write_contact_comparison(root: Path) -> list[Path]:
    rows = contact_comparison(task_rows(root))
    return _write(root, "contact_vs_paper.png", contact_markdown(rows), CONTACT_FIELDS, rows, plot_contact)


def noise_comparison(
    by_task: dict[str, list[RunResult]],
    pi1_by_task: dict[str, list[RunResult]],
    contact_root: Path | None = None,
    root: Path | None = None,
) -> list[dict]:
    """Per task and sigma: Max SR (on the noisy clip it trained on) and the final SR on the clean clip,
    mean ± std over seeds, with the env steps they trained and where the rows came from. A task without
    its own sigma = 0 runs takes the contact table's pi1 runs (``sigma_zero_runs``)."""
    rows = []
    for task in sorted(by_task):
        runs, source = list(by_task[task]), {}
        models = {noise_model(r.reference_origin) for r in runs} - {""}
        if len(models) > 1:
            raise InputError(
                root,
                "--root",
                f"the root-noise runs of {task} were made with {len(models)} noise models "
                f"({'; '.join(sorted(models))}): one figure holds one model over its σ; train them again "
                "with one (ablate root-noise --noise, --noise-velocities) into this store",
            )
        if not any(sigma_of(r.reference_origin) == 0.0 for r in runs):
            zero, source[0.0] = sigma_zero_runs(task, runs, pi1_by_task.get(task, []), contact_root)
            runs += zero
        for sigma in sorted({sigma_of(r.reference_origin) for r in runs}):
            at = [r for r in runs if sigma_of(r.reference_origin) == sigma]
            sr, sr_std, _ = _stat([r.best_success_rate for r in at], 100.0)
            clean, clean_std, _ = _stat([r.success_rate_task_reference for r in at], 100.0)
            rows.append(
                {
                    "task": task,
                    "sigma_m": sigma,
                    "seeds": len(at),
                    "env_steps": " or ".join(map(str, _budgets(at))),
                    "max_sr_pct": sr,
                    "max_sr_std_pct": sr_std,
                    "clean_sr_pct": clean,
                    "clean_sr_std_pct": clean_std,
                    "noise": next(iter(models), "") if sigma else "",
                    "source": source.get(sigma, "root-noise sweep"),
                }
            )
    return rows


def sigma_zero_runs(
    task: str, noisy: list[RunResult], contact: list[RunResult], contact_root: Path | None
) -> tuple[list[RunResult], str]:
    """The contact table's pi1 runs of ``task`` as its sigma = 0 cells, and a line saying so: those that
    trained as many env steps as its noisy runs, else those that had an evaluation there, read at it
    (``read_at``; a longer contact table budget, such as a cap set before the calibration run). Other
    pi1 runs only are an error: a figure that put a 90 M run beside 20 M ones would show the budget,
    not the noise."""
    pi1 = next(name for name, policy in ARM_POLICIES.items() if policy == "pi1")
    candidates = [r for r in contact if r.arm == pi1]
    lengths = _budgets(noisy)[::-1]
    same = [r for r in candidates if r.env_steps in lengths]
    if same or not candidates:
        return same, "the contact table's pi1"
    for n in lengths:
        cut = [read_at(r, n) for r in candidates if n in r.curve_env_steps]
        if cut:
            return cut, f"the contact table's pi1, read at its evaluation at {n:,} of {_steps(candidates)} env steps"
    raise InputError(
        contact_root,
        "--contact",
        f"the contact table's pi1 runs of {task} trained {_steps(candidates)} env steps and its root-noise "
        f"runs {_steps(noisy)}, which is none of the pi1 runs' evaluations: the sigma = 0 cells must be the "
        "same runs, so give the root-noise sweep the contact table's --steps and settings, or a budget at "
        f"one of their evaluations{_aligned(candidates, lengths[0] if lengths else 0)} "
        "(or train sigma = 0 in it: --sigmas 0,...)",
    )


def _aligned(runs: list[RunResult], near: int) -> str:
    """The budgets nearest ``near`` that end at an evaluation every run in ``runs`` (one or more) had,
    as the flags that give them (``train.learner.evaluation_env_steps``: evaluation k of a run from
    scratch is ``--steps`` at it with ``ppo.num_evals = k + 1``; the last, a partial interval, is left
    out)."""
    shared = set.intersection(*(set(r.curve_env_steps[1:-1]) for r in runs))
    below = [n for n in shared if n <= near]
    above = [n for n in shared if n > near]
    picks = ([max(below)] if below else []) + ([min(above)] if above else [])
    index = {n: i for i, n in enumerate(runs[0].curve_env_steps)}
    flags = [f"--steps {int(n)} --set ppo.num_evals={index[n] + 1}" for n in picks]
    return f", e.g. {' or '.join(flags)}" if flags else ""


def _budgets(runs: list[RunResult]) -> list[int]:
    """The env steps the runs trained, each once, in order (a row without them is left out)."""
    return sorted({r.env_steps for r in runs if r.env_steps})


def _steps(runs: list[RunResult]) -> str:
    return " or ".join(f"{n:,}" for n in _budgets(runs)) or "unknown"


def _steps_md(text: str) -> str:
    return " or ".join(f"{int(n) / 1e6:.1f} M" for n in text.split(" or ")) if text else "–"


def noise_markdown(rows: list[dict]) -> str:
    pairs = dict.fromkeys((r["task"], r["noise"]) for r in rows if r["noise"])
    models = [f"Noise on `{task}`: {model}." for task, model in pairs]
    lines = [
        f"Paper: training tolerates σ up to about {PAPER_TOLERATED_SIGMA_M:g} m and collapses above "
        f"{PAPER_COLLAPSE_SIGMA_M:g} m, on the beam and the stepping stones alike.",
        "",
        *models,
        *([""] if models else []),
        "| task | σ (m) | seeds | env steps | Max SR (%), noisy reference | final SR (%), clean reference | rows |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| `{r['task']}` | {r['sigma_m']:g} | {r['seeds']} | {_steps_md(r['env_steps'])} "
            f"| {mean_std_text(r['max_sr_pct'], r['max_sr_std_pct'], 1)} "
            f"| {mean_std_text(r['clean_sr_pct'], r['clean_sr_std_pct'], 1)} "
            f"| {r['source']} |"
        )
    return "\n".join(lines) + "\n"


def plot_noise(rows: list[dict], path: Path) -> Path:
    """Max SR (noisy reference, the paper's metric; solid) and the final SR on the clean reference
    (dashed) against sigma per task, over the paper's regimes (tolerated, collapsed)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    top = max([r["sigma_m"] for r in rows] + [2 * PAPER_COLLAPSE_SIGMA_M])
    ax.axvspan(0, PAPER_TOLERATED_SIGMA_M, color="#c7e9c0", alpha=0.6, label="paper: tolerated")
    ax.axvspan(PAPER_COLLAPSE_SIGMA_M, top * 1.05, color="#fcbba1", alpha=0.6, label="paper: collapses")
    for k, task in enumerate(dict.fromkeys(r["task"] for r in rows)):
        at = [r for r in rows if r["task"] == task]
        sigma = [r["sigma_m"] for r in at]
        motion = TASK_MOTIONS.get(task, task)
        for key, style, label in (
            ("max_sr", "-", "Max SR, noisy reference"),
            ("clean_sr", "--", "final SR, clean reference"),
        ):
            sr = [np.nan if r[f"{key}_pct"] is None else r[f"{key}_pct"] for r in at]
            std = [0.0 if r[f"{key}_std_pct"] is None else r[f"{key}_std_pct"] for r in at]
            ax.errorbar(sigma, sr, yerr=std, marker="o", ls=style, capsize=3, color=f"C{k}", label=f"{motion}: {label}")
    ax.set_xlim(0, top * 1.05)
    ax.set_ylim(-2, 102)
    ax.set_xlabel("root-position noise σ (m)")
    ax.set_ylabel("success rate (%)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def write_noise_comparison(root: Path, contact_root: Path | None) -> list[Path]:
    pi1 = task_rows(contact_root, "--contact") if contact_root is not None else {}
    rows = noise_comparison(task_rows(root), pi1, contact_root, root)
    return _write(root, "sr_vs_sigma_paper.png", noise_markdown(rows), NOISE_FIELDS, rows, plot_noise)
