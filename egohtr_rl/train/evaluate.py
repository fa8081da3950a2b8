"""Evaluation as the paper measures it: success = an episode started at the clip's first frame reaches
its end without termination. Also from every 1 s bin start, body-position error and contact agreement."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from egohtr_rl.envs.sampling import bin_bounds
from egohtr_rl.envs.tracking import TrackingEnv


def make_eval_fn(env: TrackingEnv, make_policy, num_envs: int):
    """A jitted ``eval(params, rng) -> dict``; half the envs start at frame 0, half at the bin starts."""
    bin_start, _ = bin_bounds(env.frame_bins)
    half = max(num_envs // 2, 1)
    starts = np.concatenate([np.zeros(half, int), bin_start[np.arange(num_envs - half) % env.num_bins]])
    starts = jnp.asarray(starts, jnp.int32)
    from_first = np.arange(num_envs) < half  # concrete, for boolean indexing under jit
    horizon = min(env.ref.num_frames - 1, env.max_episode_steps)

    def run(params, rng):
        policy = make_policy(params, deterministic=True)
        k_reset, k_run = jax.random.split(rng)
        state = jax.vmap(env.reset_at)(jax.random.split(k_reset, num_envs), starts)

        def body(carry, key):
            state, alive, success = carry
            action, _ = policy(state.obs, key)
            nstate = jax.vmap(env.step)(state, action)
            term = nstate.info["terminated"] > 0
            trunc = nstate.info["truncation"] > 0
            success = success | (alive & trunc)
            out = {
                "alive": alive,
                "body_err": nstate.metrics["body_pos_error_m"],
                "contact": nstate.metrics["contact_agreement"],
                "qpos0": nstate.pipeline_state.qpos[0],
            }
            alive = alive & ~term & ~trunc
            return (nstate, alive, success), out

        carry = (state, jnp.ones(num_envs, bool), jnp.zeros(num_envs, bool))
        (_, _, success), out = jax.lax.scan(body, carry, jax.random.split(k_run, horizon))
        w = out["alive"] & jnp.asarray(from_first)[None]
        denom = jnp.maximum(w.sum(), 1)
        return {
            "success_rate": jnp.mean(success[from_first]),
            "success_rate_all_bins": jnp.mean(success[~from_first]) if num_envs > half else jnp.mean(success),
            "body_pos_error_mm": 1e3 * jnp.sum(out["body_err"] * w) / denom,
            "contact_agreement_pct": 100.0 * jnp.sum(out["contact"] * w) / denom,
            "mean_episode_fraction": jnp.mean(out["alive"][:, from_first].sum(0) / horizon),
            "qpos_first_env": out["qpos0"],
        }

    return jax.jit(run)
