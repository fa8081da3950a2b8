"""The runs of each ablation: which arms, which seeds, and for the root-noise sweep the noisy clips.

The runner knows tasks, overrides, budgets and devices; what an arm means lives here. A root-noise
run trains on a noisy copy of the task's clip (``RunSpec.reference``), written into the run's own
directory before it trains, with the noise model recorded as its ``reference_origin``; the
runner then also evaluates the final policy on the clean clip (``success_rate_task_reference``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from egohtr_rl.g1motion.reference import load_reference
from egohtr_rl.g1motion.robot_io import write_npz
from egohtr_rl.motion.noise import noisy_reference
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.runner.spec import RunSpec
from egohtr_rl.tasks import load_task
from egohtr_rl.train.presets import merge

NOISY_REFERENCE = "reference_noisy.npz"  # in the run's directory


@dataclass(frozen=True)
class RootNoise:
    """Root-position noise on a reference (``egohtr_rl.motion.noise``)."""

    sigma_m: float
    kind: Literal["iid", "drift"] = "iid"
    corr_time_s: float = 1.0  # drift only
    velocities: Literal["clean", "recompute"] = "clean"  # the body linear velocities: kept or recomputed

    def origin(self, seed: int) -> dict:
        """What ``RunSpec.reference_origin`` records for the clip made with ``seed``."""
        return {
            "sigma_m": self.sigma_m,
            "kind": self.kind,
            "corr_time_s": self.corr_time_s,
            "velocities": self.velocities,
            "seed": seed,
        }


def noise_seed(run_seed: int) -> int:
    """The seed of a run's noisy reference (apart from the PPO seeds)."""
    return 1000 + run_seed


SIGMA_ARM = "sigma="  # a root-noise arm: SIGMA_ARM + the noise level in metres


def sigma_arm(sigma_m: float) -> str:
    """The root-noise sweep's arm of one noise level."""
    return f"{SIGMA_ARM}{sigma_m:g}"


def ablation_of(arm: str) -> str:
    """The ablation (``root-noise``, ``contact-reward``) whose sweeps have an arm named ``arm``: where a
    run carried to a fresh machine resumes (benchmarks/ablate_gpu.sh)."""
    if arm.startswith(SIGMA_ARM):
        return "root-noise"
    if arm in dict(CONTACT_ARMS):
        return "contact-reward"
    raise ValueError(f"no ablation has an arm named {arm!r}")


def sigma_of(origin: dict | None) -> float:
    """The noise level of a row's ``reference_origin`` (0: the clean clip)."""
    return float((origin or {}).get("sigma_m", 0.0))


def noisy_clip(clean: RobotMotion, origin: dict) -> RobotMotion:
    """The noisy clip a ``reference_origin`` records, made from the whole ``clean`` clip."""
    o = origin
    return noisy_reference(clean, o["sigma_m"], o["kind"], o["corr_time_s"], seed=o["seed"], velocities=o["velocities"])


def noise_kind(kind: str, corr_time_s: float) -> str:
    """The noise process in words, as the tables name it."""
    return "i.i.d. per frame" if kind == "iid" else f"drift, {corr_time_s:g} s correlation"


def noise_model(origin: dict | None) -> str:
    """How a row's noisy clip was made, apart from σ and its seed ("" for the clean clip): what one
    figure must hold the same over its σ. Rows from before the velocity model was an option recomputed
    the velocities."""
    if not origin or not sigma_of(origin):
        return ""
    kind = noise_kind(origin["kind"], origin["corr_time_s"])
    velocities = origin.get("velocities", "recompute")
    return f"{kind}, velocities {'kept clean' if velocities == 'clean' else 'recomputed'}"


def root_noise_runs(
    task: Path,
    out_dir: Path,
    sigmas: list[float],
    seeds: int,
    noise: RootNoise,
    overrides: dict,
    steps: int | None,
    budget_s: float | None,
) -> list[RunSpec]:
    """``seeds`` runs per noise level; a noisy run trains on ``<run dir>/reference_noisy.npz``, which
    ``write_noisy_references`` makes."""
    runs = []
    for sigma_m in sigmas:
        model = RootNoise(sigma_m, noise.kind, noise.corr_time_s, noise.velocities)
        for seed in range(seeds):
            spec = RunSpec(sigma_arm(sigma_m), seed, str(task), overrides, num_timesteps=steps, time_budget_s=budget_s)
            if sigma_m > 0:
                spec = RunSpec(
                    spec.arm,
                    seed,
                    str(task),
                    overrides,
                    reference=str(out_dir / spec.name / NOISY_REFERENCE),
                    reference_origin=model.origin(noise_seed(seed)),
                    num_timesteps=steps,
                    time_budget_s=budget_s,
                )
            runs.append(spec)
    return runs


def write_noisy_references(runs: list[RunSpec]) -> None:
    """The noisy clip of each run that has none yet, from its task's clean clip and recorded noise
    model; an existing clip is kept (a resumed run checks it against the hash in its config.json)."""
    clean: dict[str, object] = {}
    for spec in runs:
        if spec.reference is None or Path(spec.reference).is_file():
            continue
        if spec.task not in clean:
            task = load_task(spec.task)
            clean[spec.task] = load_reference(task.reference, task.terrain_mesh)
        Path(spec.reference).parent.mkdir(parents=True, exist_ok=True)
        write_npz(spec.reference, noisy_clip(clean[spec.task], spec.reference_origin))


# pi_0 tracks only; pi_1 adds the temporal foot-contact reward (the paper's contact ablation)
CONTACT_ARMS = (("pi0 tracking only", {"env": {"rewards": {"contact": 0.0}}}), ("pi1 + contact reward", {}))


def contact_reward_runs(
    task: Path, seeds: int, overrides: dict, steps: int | None, budget_s: float | None
) -> list[RunSpec]:
    return [
        RunSpec(arm, seed, str(task), merge(overrides, arm_overrides), num_timesteps=steps, time_budget_s=budget_s)
        for arm, arm_overrides in CONTACT_ARMS
        for seed in range(seeds)
    ]
