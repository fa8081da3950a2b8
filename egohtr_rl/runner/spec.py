"""A run of a queue: which task, which seed, which overrides, how long; and whether it has finished."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from egohtr_rl.atomic import write_json


@dataclass(frozen=True)
class RunSpec:
    """One training run; its directory is ``<queue out>/<name>``."""

    arm: str  # what the run stands for: a task name, or an ablation arm such as "sigma=0.05"
    seed: int
    task: str  # task file
    overrides: dict = field(default_factory=dict)  # egohtr-rl train --set style, nested
    # A clip to train on instead of the task's reference (which still shapes the terrain and contact
    # pairs, and on which the final policy is also evaluated), and how it was made (recorded in the
    # run's config.json; an ablation's business, opaque here). None: the task's own reference.
    reference: str | None = None
    reference_origin: dict = field(default_factory=dict)
    num_timesteps: int | None = None  # None: the task's ppo.num_timesteps
    time_budget_s: float | None = None  # training wall-clock, summed over resumes
    run_name: str | None = None  # default "<arm>__seed<seed>"
    init_from: str | None = None  # a checkpoint the run starts from (``train --init-from``)

    @property
    def name(self) -> str:
        return self.run_name or f"{self.arm.replace('=', '_')}__seed{self.seed}"


def write_spec(run_dir: Path, spec: RunSpec) -> None:
    write_json(run_dir / "spec.json", asdict(spec))


def read_spec(run_dir: Path) -> RunSpec:
    return RunSpec(**json.loads((run_dir / "spec.json").read_text()))


def _json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def target_steps(run_dir: Path, spec: RunSpec) -> int | None:
    """The run's env-step goal: the spec's, else the resolved config the run wrote when it started."""
    if spec.num_timesteps is not None:
        return spec.num_timesteps
    steps = _json(run_dir / "config.json").get("ppo", {}).get("num_timesteps")
    return int(steps) if isinstance(steps, (int, float)) else None


def is_finished(run_dir: Path, spec: RunSpec) -> bool:
    """Training wrote its final ``eval.json`` at the step goal, or with the wall-clock budget spent.
    A larger goal or budget than the finished run had makes it unfinished again (it resumes)."""
    final = _json(run_dir / "eval.json")
    steps, wall_s = final.get("env_steps"), final.get("wall_s")
    goal = target_steps(run_dir, spec)
    if isinstance(steps, (int, float)) and goal is not None and steps >= goal:
        return True
    return spec.time_budget_s is not None and isinstance(wall_s, (int, float)) and wall_s >= spec.time_budget_s
