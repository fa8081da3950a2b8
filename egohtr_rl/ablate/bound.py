"""What the terminations leave of a root-noise cell before any learning: a robot that tracks the clean
clip exactly, scored against each noisy clip by the env's own failure conditions
(``envs.tracking.replay_failures``, the task's thresholds). With root noise only the reference's
positions move, so a frame whose height offset passes the 0.25 m height terminations ends every
episode that reaches it, however well the policy tracks the motion.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from egohtr_rl.ablate.sweeps import RootNoise, noise_kind, noise_seed, noisy_clip
from egohtr_rl.atomic import atomic_paths, write_csv
from egohtr_rl.envs.tracking import enabled_terminations, replay_failures
from egohtr_rl.g1motion.reference import load_reference
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot import g1
from egohtr_rl.tasks import TaskSpec, task_window

BOUND_FILES = ("termination_bound.csv", "termination_bound.md")
FIELDS = (
    "task",
    "sigma_m",
    "seed",
    "noise_seed",
    "first_frame_fails_at",
    "anchor_dz_there_m",
    "failing_frames",
    "start_frames_clear_pct",
    "frames",
)


@dataclass(frozen=True)
class NoiseBound:
    """One noisy clip (a root-noise run's: the sweep's noise seed for run ``seed``) against the clean one."""

    task: str
    sigma_m: float
    seed: int
    noise_seed: int
    first_frame_fails_at: int | None  # the frame that ends an episode from frame 0; None: it reaches the end
    anchor_dz_there_m: float | None  # the noisy reference's anchor height less the clean one's, at that frame
    failing_frames: int  # of frames 1..T-1, those that end any episode reaching them
    start_frames_clear_pct: float  # of the start frames 0..T-2, those whose episode reaches the end
    frames: int

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in FIELDS}


def failing_frames(clean: RobotMotion, noisy: RobotMotion, terminations) -> np.ndarray:
    """(T,) bool: frame t fails when the robot stands in the clean clip's pose there and the reference is
    the noisy clip's frame t (the conditions ``terminations``, a TerminationConfig, turns on)."""
    idx = [clean.body_index(b) for b in g1.TRACKED_BODIES]
    enabled = tuple(k for k in enabled_terminations(terminations) if k != "nonfinite")
    if not enabled:
        return np.zeros(clean.num_frames, bool)

    def one(pos, quat, ref_pos, ref_quat):
        causes = replay_failures(pos, quat, ref_pos, ref_quat, terminations, enabled)
        return jnp.any(jnp.stack([causes[k] for k in enabled]))

    arrays = (clean.body_pos_w, clean.body_quat_w, noisy.body_pos_w, noisy.body_quat_w)
    return np.asarray(jax.vmap(one)(*(jnp.asarray(a[:, idx], jnp.float32) for a in arrays)))


def episodes_clear(fails: np.ndarray) -> np.ndarray:
    """(T-1,) bool: whether an episode from start frame f (0..T-2) reaches the clip's end; each control
    step scores the frame it reaches, so frames f+1..T-1 count (the env's ``step``)."""
    from_here = np.logical_or.accumulate(fails[::-1])[::-1]  # any failing frame at t or later
    return ~from_here[1:]


def noise_bounds(task: TaskSpec, terminations, model: RootNoise, sigmas: list[float], seeds: int) -> list[NoiseBound]:
    """Per sigma and run seed, the noisy clip the root-noise sweep trains that run on, scored."""
    whole = load_reference(task.reference, task.terrain_mesh)
    clean = task_window(task, whole)
    anchor = clean.body_index(g1.ANCHOR_BODY)
    rows = []
    for sigma in sigmas:
        for seed in range(seeds):
            # as the sweep does: the run's recorded origin, noise over the whole clip, then the task's window
            origin = RootNoise(sigma, model.kind, model.corr_time_s, model.velocities).origin(noise_seed(seed))
            noisy = task_window(task, noisy_clip(whole, origin))
            fails = failing_frames(clean, noisy, terminations)
            later = np.flatnonzero(fails[1:]) + 1
            first = int(later[0]) if later.size else None
            rows.append(
                NoiseBound(
                    task.name,
                    sigma,
                    seed,
                    noise_seed(seed),
                    first,
                    None
                    if first is None
                    else float(noisy.body_pos_w[first, anchor, 2] - clean.body_pos_w[first, anchor, 2]),
                    int(later.size),
                    float(100 * episodes_clear(fails).mean()),
                    clean.num_frames,
                )
            )
    return rows


def bound_markdown(rows: list[NoiseBound], model: RootNoise) -> str:
    lines = [
        f"A robot that tracks the clean clip exactly, against each run's noisy clip "
        f"({noise_kind(model.kind, model.corr_time_s)}, "
        "the sweep's noise seeds), scored by the task's terminations.",
        "",
        "| task | σ (m) | run seed | an episode from frame 0 | failing frames | start frames whose episode "
        "reaches the end |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        first = (
            f"reaches the end (frame {r.frames - 1})"
            if r.first_frame_fails_at is None
            else f"fails at frame {r.first_frame_fails_at} (height offset {r.anchor_dz_there_m:+.3f} m)"
        )
        lines.append(
            f"| `{r.task}` | {r.sigma_m:g} | {r.seed} | {first} | {r.failing_frames} "
            f"| {r.start_frames_clear_pct:.1f} % |"
        )
    return "\n".join(lines) + "\n"


def write_bounds(out: Path, rows: list[NoiseBound], model: RootNoise) -> list[Path]:
    """termination_bound.csv and .md in ``out``, together."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / n for n in BOUND_FILES]
    with atomic_paths(*paths) as (csv_tmp, md_tmp):
        write_csv(csv_tmp, FIELDS, [r.to_dict() for r in rows])
        md_tmp.write_text(bound_markdown(rows, model))
    return paths
