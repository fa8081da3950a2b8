"""Evaluation that estimates a success rate, as mjlab's tracking ``evaluate.py`` measures it.

Success: an episode started at the clip's first (valid) frame reaches the clip's last frame without
termination; the training episode cap does not apply. By default every episode keeps the training
reset distribution (reset noise) and, for the hardware variant, its observation noise and per-episode
randomisation, with the foot pushes removed: deterministic policy, random starts, so the success rate
is a fraction of many different episodes rather than 0 or 1 of identical copies. Beside it runs one
noise-free episode (the reference state itself, nominal robot, clean observations):
``success_noise_free``, and its rollout is the one rendered.

Half the envs start at the first frame; the other half at evenly spaced valid frames of every bin that
has one (a bin without a valid start is never scored), each running to the clip's end under the same
noise, which gives the success rate per bin: where along the clip the policy fails.

What makes the failures visible: each episode's start frame, end frame and the termination that ended
it (``episode_table``), and, step by step, the noise-free episode's feet against their reference
footholds and what each reward term paid it, with the feet of the first-frame episodes still running
averaged beside (``EvalLayout.step_columns``, ``step_table``).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from egohtr_rl.envs.sampling import bin_bounds
from egohtr_rl.envs.tracking import SIDES, TrackingEnv

# the noise-free episode's feet at each step: xy and height error to the reference foot (m), whether the
# foot counts as loaded (``TrackingEnv``'s metrics of these names)
FOOT_FIELDS = tuple(f"{q}/{side}" for q in ("foot_xy_error_m", "foot_z_error_m", "foot_loaded") for side in SIDES)


@dataclass(frozen=True)
class EvalLayout:
    """How an env's evaluation result is laid out: its terminations (``episode_cause`` indexes them)
    and the columns of ``steps_per_step``, in order."""

    terminations: tuple[str, ...]
    step_columns: tuple[str, ...]


def eval_layout(env: TrackingEnv) -> EvalLayout:
    """The noise-free episode's feet, the reference's contact labels at its frame, what each active
    reward term paid it (weight x term, per second), then the first-frame episodes still running: the
    sum of their feet's xy errors and their count."""
    columns = FOOT_FIELDS + tuple(f"ref_contact/{side}" for side in SIDES)
    columns += tuple(f"reward/{t.name}" for t in env.reward_terms)
    columns += tuple(f"first_frame_sum_foot_xy_error_m/{side}" for side in SIDES) + ("first_frame_running",)
    return EvalLayout(tuple(env.terminations), columns)


def eval_starts(valid_start: np.ndarray, frame_bins: np.ndarray, num_envs: int) -> tuple[np.ndarray, np.ndarray]:
    """(start frame, bin or -1 for the first-frame group) of each of ``num_envs`` evaluation envs.

    The first ``num_envs // 2`` start at the first valid frame; the rest go round-robin over the bins
    with a valid start, each bin's envs at evenly spaced valid frames inside it.
    """
    valid_start = np.asarray(valid_start, bool)
    frame_bins = np.asarray(frame_bins)
    if not valid_start.any():
        raise ValueError("the clip has no valid start frame")
    half = max(num_envs // 2, 1)
    start, length = bin_bounds(frame_bins)
    bins = [b for b in range(len(start)) if valid_start[start[b] : start[b] + length[b]].any()]
    n_rest = num_envs - half
    frames, groups = [int(np.argmax(valid_start))] * half, [-1] * half
    per_bin = np.bincount(np.arange(n_rest) % len(bins), minlength=len(bins))  # round-robin
    for b, k in zip(bins, per_bin):
        candidates = start[b] + np.flatnonzero(valid_start[start[b] : start[b] + length[b]])
        picks = candidates[np.linspace(0, len(candidates) - 1, k).round().astype(int)] if k else []
        frames += [int(f) for f in picks]
        groups += [b] * k
    return np.array(frames, np.int32), np.array(groups, np.int32)


def evaluation_key(seed: int, step: int) -> jax.Array:
    """The RNG key of the evaluation of a run (PPO ``seed``) at env ``step``: training and
    ``egohtr-rl eval`` of the same checkpoint draw the same noisy episodes."""
    return jax.random.fold_in(jax.random.PRNGKey(seed + 1), step)


PROGRESS_EVERY_STEPS = 25  # how often an evaluation with ``progress`` reports (0.5 s of the clip)


def make_eval_fn(env: TrackingEnv, make_policy, num_envs: int, noisy: bool = True, progress=None):
    """A jitted ``eval(params, rng) -> dict`` (see the module docstring) over ``num_envs`` episodes
    (half from the first frame) plus the noise-free one; ``noisy=False`` starts every episode noise-free.
    ``progress(steps_done, horizon_steps, episodes_running)``, if given, is called from the device every
    ``PROGRESS_EVERY_STEPS`` control steps (for a progress bar; the results do not depend on it)."""
    starts_np, groups_np = eval_starts(np.asarray(env.valid_start), np.asarray(env.frame_bins), num_envs)
    first_frame = starts_np[groups_np < 0][0]
    starts_np = np.append(starts_np, first_frame)  # the last env: the noise-free episode
    groups_np = np.append(groups_np, -2)
    n = num_envs + 1
    starts = jnp.asarray(starts_np)
    first = groups_np == -1  # concrete, for boolean indexing under jit
    in_bins = groups_np >= 0
    scale = np.where(groups_np == -2, 0.0, 1.0 if noisy else 0.0).astype(np.float32)
    last_frame = env.ref.num_frames - 1
    horizon = int(last_frame - starts_np.min())
    steps_needed = jnp.asarray(last_frame - starts_np, jnp.float32)
    num_bins = env.num_bins
    onehot = jnp.asarray((groups_np[:, None] == np.arange(num_bins)[None]).astype(np.float32))  # (N, B)
    per_bin = onehot.sum(0)
    columns = eval_layout(env).step_columns

    def run(params, rng):
        policy = make_policy(params, deterministic=True)
        k_reset, k_run = jax.random.split(rng)
        reset = jax.vmap(lambda k, f, s: env.reset_at(k, f, noise_scale=s, hardware_scale=s, push_scale=0.0))
        state = reset(jax.random.split(k_reset, n), starts, jnp.asarray(scale))
        start_root_vel_w = state.pipeline_state.qvel[:, 0:3]  # the free joint's linear velocity: world frame
        keys = jax.random.split(k_run, horizon)

        # a while loop, not a scan over the whole horizon: it stops once every episode has ended (early in
        # training most end within a second), with the same sums as the scan of every step would give
        def running(carry):
            t, _, alive = carry[:3]
            return (t < horizon) & jnp.any(alive)

        def body(carry):
            t, state, alive, success, end_frame, cause, sums, qpos, table = carry
            action, _ = policy(state.obs, keys[t])
            nstate = jax.vmap(env.step)(state, action)
            term = nstate.info["terminated"] > 0
            frame = nstate.info["frame"]
            fired = jnp.stack([nstate.metrics[_cause_metric(k)] > 0 for k in env.terminations], axis=-1)  # (N, C)
            cause = jnp.where(alive & term, jnp.argmax(fired, axis=-1).astype(jnp.int32), cause)
            reached = alive & ~term & (frame >= last_frame)
            w = (alive & first).astype(jnp.float32)  # first-frame episodes still running at this step
            sums = {
                "body_err": sums["body_err"] + jnp.sum(nstate.metrics["body_pos_error_m"] * w),
                "contact": sums["contact"] + jnp.sum(nstate.metrics["contact_agreement"] * w),
                "weight": sums["weight"] + jnp.sum(w),
                "alive_steps": sums["alive_steps"] + alive,
            }
            qpos = qpos.at[t].set(nstate.pipeline_state.qpos[-1])
            row = [_step_value(env, nstate, frame, w, c) for c in columns]
            table = table.at[t].set(jnp.stack(row).astype(table.dtype))
            end_frame = jnp.where(alive & term, frame, end_frame)
            alive = alive & ~term & (frame < last_frame)
            if progress is not None:
                jax.lax.cond(
                    (t + 1) % PROGRESS_EVERY_STEPS == 0,
                    lambda: jax.debug.callback(progress, t + 1, horizon, jnp.sum(alive)),
                    lambda: None,
                )
            return t + 1, nstate, alive, success | reached, end_frame, cause, sums, qpos, table

        sums = {
            "body_err": jnp.zeros(()),
            "contact": jnp.zeros(()),
            "weight": jnp.zeros(()),
            "alive_steps": jnp.zeros(n, jnp.int32),
        }
        qpos = jnp.zeros((horizon, env.mj_model.nq), state.pipeline_state.qpos.dtype)
        table = jnp.zeros((horizon, len(columns)), jnp.float32)
        carry = (
            jnp.zeros((), jnp.int32),
            state,
            jnp.ones(n, bool),
            jnp.zeros(n, bool),
            jnp.full(n, last_frame, jnp.int32),
            jnp.full(n, -1, jnp.int32),
            sums,
            qpos,
            table,
        )
        steps, _, _, success, end_frame, cause, sums, qpos, table = jax.lax.while_loop(running, body, carry)
        denom = jnp.maximum(sums["weight"], 1.0)
        fraction = sums["alive_steps"] / jnp.maximum(steps_needed, 1.0)
        s = success.astype(jnp.float32)
        return {
            "success_rate": jnp.mean(s[first]),
            "success_noise_free": s[-1],
            "success_rate_all_bins": jnp.mean(s[in_bins]) if in_bins.any() else jnp.mean(s[first]),
            "body_pos_error_mm": 1e3 * sums["body_err"] / denom,
            "contact_agreement_pct": 100.0 * sums["contact"] / denom,
            "mean_episode_fraction": jnp.mean(fraction[first]),
            "mean_end_frame": jnp.mean(end_frame[first].astype(jnp.float32)),
            "noise_free_end_frame": end_frame[-1].astype(jnp.float32),
            "bin_success_rate": jnp.where(per_bin > 0, s @ onehot / jnp.maximum(per_bin, 1.0), jnp.nan),
            "bin_end_frame": jnp.where(
                per_bin > 0, end_frame.astype(jnp.float32) @ onehot / jnp.maximum(per_bin, 1.0), jnp.nan
            ),
            "rollout_steps": steps,
            "qpos_noise_free": qpos,
            "episode_start_frame": starts,
            "episode_end_frame": end_frame,
            "episode_cause": cause,
            "episode_group": jnp.asarray(groups_np),
            "episode_start_root_vel_w": start_root_vel_w,  # (N, 3) m/s, reset noise included
            "steps_per_step": table,
        }

    return jax.jit(run)


def _step_value(env: TrackingEnv, nstate, frame, first_running, column: str):
    """One ``EvalLayout.step_columns`` entry after a step (the noise-free episode is the batch's last)."""
    if column.startswith("ref_contact/"):
        return env.ref.contact[frame[-1], SIDES.index(column.split("/")[1])]
    if column.startswith("reward/"):
        return float(getattr(env.cfg.rewards, column.split("/")[1])) * nstate.metrics[column][-1]
    if column.startswith("first_frame_sum_"):
        return jnp.sum(nstate.metrics[column.removeprefix("first_frame_sum_")] * first_running)
    if column == "first_frame_running":
        return jnp.sum(first_running)
    return nstate.metrics[column][-1]


def _cause_metric(name: str) -> str:
    return "nonfinite" if name == "nonfinite" else f"termination/{name}"


def episode_table(result: dict, terminations: tuple[str, ...]) -> list[dict]:
    """One row per evaluation episode: its group ("first_frame", "bin", "noise_free"), start and end
    frame, the termination that ended it (None: it reached the clip's last frame) and the root's
    horizontal speed at its start (reset noise included; results from before it was recorded lack it)."""
    groups = {-2: "noise_free", -1: "first_frame"}
    vel = result.get("episode_start_root_vel_w")
    speeds = np.linalg.norm(np.asarray(vel)[:, :2], axis=1) if vel is not None else None
    columns = ("episode_group", "episode_start_frame", "episode_end_frame", "episode_cause")
    rows = []
    for i, (g, start, end, cause) in enumerate(zip(*(np.asarray(result[k]) for k in columns))):
        row = {
            "group": groups.get(int(g), "bin"),
            "start_frame": int(start),
            "end_frame": int(end),
            "termination": terminations[int(cause)] if cause >= 0 else None,
        }
        if speeds is not None:
            row["start_speed_xy_m_s"] = round(float(speeds[i]), 4)
        rows.append(row)
    return rows


def termination_counts(episodes: list[dict], group: str = "first_frame") -> dict:
    """How many of ``group``'s episodes each termination ended (``reached_end``: none did)."""
    out: dict[str, int] = {}
    for e in episodes:
        if e["group"] == group:
            key = e["termination"] or "reached_end"
            out[key] = out.get(key, 0) + 1
    return dict(sorted(out.items()))


def step_table(result: dict, layout: EvalLayout) -> list[dict]:
    """One row per control step the evaluation ran: the noise-free episode's columns (empty once it
    has ended), at its frame (its start + step), and the mean foot xy error over the first-frame
    episodes still running."""
    steps = int(result["rollout_steps"])
    table = np.asarray(result["steps_per_step"])[:steps]
    start = int(np.asarray(result["episode_start_frame"])[-1])
    noise_free_end = int(result["noise_free_end_frame"])
    col = {c: i for i, c in enumerate(layout.step_columns)}
    rows = []
    for t, values in enumerate(table):
        frame = start + t + 1
        ended = frame > noise_free_end  # the noise-free episode has ended: its columns stay empty
        out = {"step": t + 1, "frame": frame}
        for c in layout.step_columns:
            if c.startswith("first_frame_"):
                continue
            v = float(values[col[c]])
            out[c] = float("nan") if ended else (int(v) if c.startswith("ref_contact/") else round(v, 4))
        running = float(values[col["first_frame_running"]])
        for side in SIDES:
            total = float(values[col[f"first_frame_sum_foot_xy_error_m/{side}"]])
            out[f"first_frame_mean_foot_xy_error_m/{side}"] = round(total / running, 4) if running else float("nan")
        out["first_frame_running"] = int(running)
        rows.append(out)
    return rows


def noise_free_rollout(result: dict) -> np.ndarray:
    """The noise-free episode's qpos at each control step the evaluation ran (``rollout_steps`` rows:
    until every episode had ended or the clip's last frame), for its video and ``eval_qpos.npy``."""
    return np.asarray(result["qpos_noise_free"])[: int(result["rollout_steps"])]


def bin_table(result: dict, frame_bins: np.ndarray, fps: float) -> list[dict]:
    """Rows of the per-bin result: bin, start time (s), success rate, mean frame reached; scored bins only."""
    start, _ = bin_bounds(np.asarray(frame_bins))
    rows = []
    for b, (sr, end) in enumerate(zip(np.asarray(result["bin_success_rate"]), np.asarray(result["bin_end_frame"]))):
        if np.isfinite(sr):
            rows.append(
                {
                    "bin": b,
                    "start_s": round(float(start[b] / fps), 3),
                    "success_rate": float(sr),
                    "mean_end_frame": float(end),
                }
            )
    return rows
