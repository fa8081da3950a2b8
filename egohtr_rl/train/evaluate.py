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


def evaluation_key(seed: int, step: int) -> jax.Array:
    """The RNG key of the evaluation of a run (PPO ``seed``) at env ``step``: training and
    ``egohtr-rl eval`` of the same checkpoint draw the same noisy episodes."""
    return jax.random.fold_in(jax.random.PRNGKey(seed + 1), step)


def make_eval_fn(env: TrackingEnv, make_policy, num_envs: int, noisy: bool = True):
    """A jitted ``eval(params, rng) -> dict`` (see the module docstring) over ``num_envs`` episodes
    (half from the first frame) plus the noise-free one; ``noisy=False`` starts every episode noise-free."""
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

    def run(params, rng):
        policy = make_policy(params, deterministic=True)
        k_reset, k_run = jax.random.split(rng)
        reset = jax.vmap(lambda k, f, s: env.reset_at(k, f, noise_scale=s, hardware_scale=s, push_scale=0.0))
        state = reset(jax.random.split(k_reset, n), starts, jnp.asarray(scale))
        keys = jax.random.split(k_run, horizon)

        # a while loop, not a scan over the whole horizon: it stops once every episode has ended (early in
        # training most end within a second), with the same sums as the scan of every step would give
        def running(carry):
            t, _, alive = carry[:3]
            return (t < horizon) & jnp.any(alive)

        def body(carry):
            t, state, alive, success, end_frame, sums, qpos = carry
            action, _ = policy(state.obs, keys[t])
            nstate = jax.vmap(env.step)(state, action)
            term = nstate.info["terminated"] > 0
            frame = nstate.info["frame"]
            reached = alive & ~term & (frame >= last_frame)
            w = (alive & first).astype(jnp.float32)  # first-frame episodes still running at this step
            sums = {
                "body_err": sums["body_err"] + jnp.sum(nstate.metrics["body_pos_error_m"] * w),
                "contact": sums["contact"] + jnp.sum(nstate.metrics["contact_agreement"] * w),
                "weight": sums["weight"] + jnp.sum(w),
                "alive_steps": sums["alive_steps"] + alive,
            }
            qpos = qpos.at[t].set(nstate.pipeline_state.qpos[-1])
            end_frame = jnp.where(alive & term, frame, end_frame)
            alive = alive & ~term & (frame < last_frame)
            return t + 1, nstate, alive, success | reached, end_frame, sums, qpos

        sums = {
            "body_err": jnp.zeros(()),
            "contact": jnp.zeros(()),
            "weight": jnp.zeros(()),
            "alive_steps": jnp.zeros(n, jnp.int32),
        }
        qpos = jnp.zeros((horizon, env.mj_model.nq), state.pipeline_state.qpos.dtype)
        carry = (
            jnp.zeros((), jnp.int32),
            state,
            jnp.ones(n, bool),
            jnp.zeros(n, bool),
            jnp.full(n, last_frame, jnp.int32),
            sums,
            qpos,
        )
        steps, _, _, success, end_frame, sums, qpos = jax.lax.while_loop(running, body, carry)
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
        }

    return jax.jit(run)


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
