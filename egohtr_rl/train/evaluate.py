"""Evaluation as the paper and mjlab's PLAY configuration measure it.

Success: an episode started at the clip's first (valid) frame reaches the clip's last frame without
termination; the training episode cap does not apply. Starts are the reference state itself (no
reset noise) unless asked otherwise. Half the envs start at the first frame; the other half at
evenly spaced valid frames of every bin that has one (a bin without a valid start is never scored),
each running to the clip's end, which gives the success rate per bin: where along the clip the
policy fails.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from egohtr_rl.envs.sampling import bin_bounds
from egohtr_rl.envs.tracking import TrackingEnv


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


def make_eval_fn(env: TrackingEnv, make_policy, num_envs: int, reset_noise: bool = False):
    """A jitted ``eval(params, rng) -> dict`` (see the module docstring); ``reset_noise`` starts from
    the training reset distribution instead of the reference state."""
    starts_np, groups_np = eval_starts(np.asarray(env.valid_start), np.asarray(env.frame_bins), num_envs)
    starts = jnp.asarray(starts_np)
    first = groups_np < 0  # concrete, for boolean indexing under jit
    last_frame = env.ref.num_frames - 1
    horizon = int(last_frame - starts_np.min())
    steps_needed = jnp.asarray(last_frame - starts_np, jnp.float32)
    num_bins = env.num_bins
    onehot = jnp.asarray((groups_np[:, None] == np.arange(num_bins)[None]).astype(np.float32))  # (N, B)
    per_bin = onehot.sum(0)
    noise = 1.0 if reset_noise else 0.0

    def run(params, rng):
        policy = make_policy(params, deterministic=True)
        k_reset, k_run = jax.random.split(rng)
        state = jax.vmap(lambda k, f: env.reset_at(k, f, noise))(jax.random.split(k_reset, num_envs), starts)

        def body(carry, key):
            state, alive, success, end_frame = carry
            action, _ = policy(state.obs, key)
            nstate = jax.vmap(env.step)(state, action)
            term = nstate.info["terminated"] > 0
            frame = nstate.info["frame"]
            reached = alive & ~term & (frame >= last_frame)
            out = {
                "alive": alive,
                "body_err": nstate.metrics["body_pos_error_m"],
                "contact": nstate.metrics["contact_agreement"],
                "qpos0": nstate.pipeline_state.qpos[0],
            }
            end_frame = jnp.where(alive & term, frame, end_frame)
            alive = alive & ~term & (frame < last_frame)
            return (nstate, alive, success | reached, end_frame), out

        carry = (state, jnp.ones(num_envs, bool), jnp.zeros(num_envs, bool), jnp.full(num_envs, last_frame))
        (_, _, success, end_frame), out = jax.lax.scan(body, carry, jax.random.split(k_run, horizon))
        w = out["alive"] & jnp.asarray(first)[None]
        denom = jnp.maximum(w.sum(), 1)
        fraction = out["alive"].sum(0) / jnp.maximum(steps_needed, 1.0)
        s = success.astype(jnp.float32)
        return {
            "success_rate": jnp.mean(s[first]),
            "success_rate_all_bins": jnp.mean(s[~first]) if (~first).any() else jnp.mean(s),
            "body_pos_error_mm": 1e3 * jnp.sum(out["body_err"] * w) / denom,
            "contact_agreement_pct": 100.0 * jnp.sum(out["contact"] * w) / denom,
            "mean_episode_fraction": jnp.mean(fraction[first]),
            "mean_end_frame": jnp.mean(end_frame[first].astype(jnp.float32)),
            "bin_success_rate": jnp.where(per_bin > 0, s @ onehot / jnp.maximum(per_bin, 1.0), jnp.nan),
            "bin_end_frame": jnp.where(per_bin > 0, end_frame.astype(jnp.float32) @ onehot / jnp.maximum(per_bin, 1.0), jnp.nan),
            "qpos_first_env": out["qpos0"],
        }

    return jax.jit(run)


def bin_table(result: dict, frame_bins: np.ndarray, fps: float) -> list[dict]:
    """Rows of the per-bin result: bin, start time (s), success rate, mean frame reached; scored bins only."""
    start, _ = bin_bounds(np.asarray(frame_bins))
    rows = []
    for b, (sr, end) in enumerate(zip(np.asarray(result["bin_success_rate"]), np.asarray(result["bin_end_frame"]))):
        if np.isfinite(sr):
            rows.append({"bin": b, "start_s": round(float(start[b] / fps), 3), "success_rate": float(sr), "mean_end_frame": float(end)})
    return rows
