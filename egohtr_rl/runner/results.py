"""One results row per finished run, the same for ``train TASK...`` and ``ablate``, and for the stores.

Every number comes from the run's own files: ``eval.json`` (the final whole-clip evaluation and its
per-bin table, plus ``success_rate_task_reference`` for a run that trained on a substitute clip) and
``metrics.csv`` (the evaluation curve). "To SR 50 %" is the paper's Conv (``runner.curves``): the first
evaluation where the mean SR of the last three reaches 50 %.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egohtr_rl.runner.curves import first_reaching
from egohtr_rl.runner.spec import RunSpec
from egohtr_rl.tasks import load_task
from egohtr_rl.train.metrics_file import metric_columns

# The curve columns of a row, stored as the store's ``<run>.csv``.
CURVE_COLUMNS = ("env_steps", "wall_s", "success_rate")


@dataclass(frozen=True)
class RunResult:
    run: str  # run name (its directory under the queue's --out)
    arm: str  # a task name, or an ablation arm such as "sigma=0.05"
    seed: int
    task: str  # task name
    terrain: str  # mesh file name, or "flat"
    clip_s: float | None
    success_rate: float | None  # final evaluation, on the clip the run trained on
    success_rate_task_reference: float | None  # the same policy on the task's own clip (equal unless substituted)
    bin_success_rate: list[float]
    best_success_rate: float | None  # the paper's Max SR: best evaluation of the curve
    env_steps_to_best: float | None
    wall_s_to_best: float | None
    env_steps_to_sr50: float | None  # the paper's Conv; None: never reached
    wall_s_to_sr50: float | None
    body_pos_error_mm: float | None
    contact_agreement_pct: float | None
    env_steps: int | None
    wall_s: float | None
    device: str | None
    reference_origin: dict | None  # how a substitute clip was made (e.g. the root-noise model), else None
    curve_env_steps: list[float]
    curve_wall_s: list[float]
    curve_success_rate: list[float]
    node: str | None = None  # the machine that trained it (a Ray node: host/node id), None before it was recorded
    # the final evaluation's first-frame episodes ended per support phase of the reference (eval.json's
    # ``first_frame_ends_by_phase``): where a run fails, kept after its checkpoints are gone; None
    # before it was recorded
    first_frame_ends_by_phase: list[dict] | None = None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, row: dict) -> RunResult:
        """A row as a store holds it (unknown keys are an error: the store is from another version)."""
        return cls(**row)

    def curve(self) -> dict[str, list]:
        return {name: getattr(self, f"curve_{name}") for name in CURVE_COLUMNS}


def read_at(row: RunResult, env_steps: int) -> RunResult:
    """``row`` as it read at its evaluation at ``env_steps`` (a point of its curve): Max SR, Conv and the
    final SR from the curve up to there. Nothing in this PPO is tied to the budget but the evaluation
    spacing (the learning rate adapts to the KL; evaluations draw from their own key), so this is the
    run that budget would have trained. What only a final evaluation gives (the per-bin table, body
    error, contact agreement, where the first-frame episodes ended, the SR on the task's own clip where
    the run trained on a substitute) is None (the per-bin table: empty)."""
    at = [i for i, n in enumerate(row.curve_env_steps) if n == env_steps]
    if not at:
        raise ValueError(f"{row.run} has no evaluation at {env_steps:,} env steps")
    end = at[0] + 1
    steps, wall_s, sr = (
        np.asarray(c[:end], float) for c in (row.curve_env_steps, row.curve_wall_s, row.curve_success_rate)
    )
    return dataclasses.replace(
        row,
        success_rate=float(sr[-1]),
        success_rate_task_reference=float(sr[-1]) if row.reference_origin is None else None,
        bin_success_rate=[],
        body_pos_error_mm=None,
        contact_agreement_pct=None,
        first_frame_ends_by_phase=None,
        env_steps=int(env_steps),
        wall_s=float(wall_s[-1]),
        **curve_fields(steps, wall_s, sr),
    )


def curve_fields(steps: np.ndarray, wall_s: np.ndarray, sr: np.ndarray) -> dict:
    """A row's fields that come from its evaluation curve: Max SR and Conv (``runner.curves``), where
    each came, and the curve itself."""
    reach = first_reaching(sr)
    best = int(np.argmax(sr)) if len(sr) else None
    at = lambda a, i: None if i is None else float(a[i])  # noqa: E731
    return {
        "best_success_rate": at(sr, best),
        "env_steps_to_best": at(steps, best),
        "wall_s_to_best": at(wall_s, best),
        "env_steps_to_sr50": at(steps, reach),
        "wall_s_to_sr50": at(wall_s, reach),
        "curve_env_steps": steps.tolist(),
        "curve_wall_s": wall_s.tolist(),
        "curve_success_rate": sr.tolist(),
    }


def run_result(run_dir: Path, spec: RunSpec) -> RunResult | None:
    """The row of a finished run, or None while the run has no final ``eval.json``."""
    path = run_dir / "eval.json"
    if not path.is_file():
        return None
    final = json.loads(path.read_text())
    task = load_task(spec.task)
    steps, wall_s, sr = metric_columns(run_dir, *CURVE_COLUMNS)
    return RunResult(
        run=spec.name,
        arm=spec.arm,
        seed=spec.seed,
        task=task.name,
        terrain="flat" if task.terrain_mesh is None else task.terrain_mesh.name,
        clip_s=final.get("clip_s"),
        success_rate=final.get("success_rate"),
        success_rate_task_reference=final.get("success_rate_task_reference", final.get("success_rate")),
        bin_success_rate=[b["success_rate"] for b in final.get("bins", [])],
        body_pos_error_mm=final.get("body_pos_error_mm"),
        contact_agreement_pct=final.get("contact_agreement_pct"),
        env_steps=final.get("env_steps"),
        wall_s=final.get("wall_s"),
        device=final.get("device"),
        reference_origin=spec.reference_origin or None,
        node=final.get("node"),
        first_frame_ends_by_phase=final.get("first_frame_ends_by_phase"),
        **curve_fields(steps, wall_s, sr),
    )
