"""The batched wrapper PPO trains through: adaptive start frames, resets, episode bookkeeping.

Replaces brax's EpisodeWrapper + AutoResetWrapper (which would restart every env from the same
first state): finished episodes restart at frames drawn from the adaptive bin distribution,
computed from the whole batch's failures. ``begin_iteration`` (the learner calls it before each
PPO iteration's unroll) folds the last iteration's failures into that distribution and refills a
pool of fresh start states from it; during the unroll, an env whose episode ended takes the pool's
next state, so a reset (``make_data`` and a full forward pass) is computed once per pool entry
rather than for every env at every step.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import State, Wrapper

from egohtr_rl.envs import jmath
from egohtr_rl.envs.sampling import (
    bin_bounds,
    bin_probabilities,
    charged_failure_counts,
    sample_frames,
    update_failures,
    with_first_frame_share,
)
from egohtr_rl.envs.tracking import TrackingEnv

# wrapper-level entries of ``State.info`` (the rest is per env, from the tracking env)
KEEP_KEYS = ("bin_failures", "bin_fail_counts", "wrapper_rng", "pool", "pool_next", "episode_metrics", "episode_done")
# per-env entries of a fresh episode (the tracking env's info)
FRESH_KEYS = ("dr", "rng", "frame", "start_frame", "steps", "last_action", "load_history", "push_in_steps")


class AdaptiveStartWrapper(Wrapper):
    def __init__(self, env: TrackingEnv):
        super().__init__(env)
        self.tenv = env
        valid = np.asarray(env.valid_start)
        start, length = bin_bounds(env.frame_bins)
        self.bin_start = jnp.asarray(start, jnp.int32)
        self.bin_len = jnp.asarray(length, jnp.int32)
        self.valid_bins = jnp.asarray(np.logical_or.reduceat(valid, start))  # any valid start frame per bin
        self.first_frame = int(np.argmax(valid))  # where the noisy evaluation starts

    def pool_size(self, num_envs: int) -> int:
        """Fresh states per iteration for a batch of ``num_envs`` (0: a reset per env per step)."""
        fraction = self.tenv.cfg.sampling.reset_pool_fraction
        return 0 if fraction <= 0 else max(1, math.ceil(fraction * num_envs))

    def _sample(self, rng, failures, n):
        cfg = self.tenv.cfg.sampling
        probs = bin_probabilities(failures, self.valid_bins, cfg.uniform_floor)
        if cfg.first_frame_share <= 0:  # the key unsplit: the same draws as before the option existed
            return sample_frames(rng, probs, self.bin_start, self.bin_len, self.tenv.valid_start, n)
        k_bins, k_share = jax.random.split(rng)
        frames = sample_frames(k_bins, probs, self.bin_start, self.bin_len, self.tenv.valid_start, n)
        return with_first_frame_share(k_share, frames, self.first_frame, cfg.first_frame_share)

    def _fresh(self, rng, failures, n) -> dict:
        """``n`` fresh episodes at frames drawn from ``failures``: their physics state, obs and env info."""
        k_frames, k_reset = jax.random.split(rng)
        s = jax.vmap(self.tenv.reset_at)(jax.random.split(k_reset, n), self._sample(k_frames, failures, n))
        return {"pipeline_state": s.pipeline_state, "obs": s.obs, "info": {k: s.info[k] for k in FRESH_KEYS}}

    @staticmethod
    def failures(state: State) -> jax.Array:
        """The smoothed per-bin failure counts the start frames are drawn from (shared by the batch)."""
        return state.info["bin_failures"]

    @staticmethod
    def with_failures(state: State, failures: jax.Array) -> State:
        """``state`` with its failure counts replaced, e.g. restored from a checkpoint."""
        return state.replace(info={**state.info, "bin_failures": jnp.asarray(failures, jnp.float32)})

    def reset(self, rng: jax.Array) -> State:
        n = rng.shape[0]
        k_frames, k_wrap, k_pool = jax.random.split(rng[0], 3)
        failures = jnp.zeros(self.tenv.num_bins)
        state = jax.vmap(self.tenv.reset_at)(rng, self._sample(k_frames, failures, n))
        info = dict(state.info)
        info["bin_failures"] = failures
        info["bin_fail_counts"] = jnp.zeros(self.tenv.num_bins)
        info["wrapper_rng"] = k_wrap
        pool = self.pool_size(n)
        info["pool"] = self._fresh(k_pool, failures, pool) if pool else {}
        info["pool_next"] = jnp.zeros((), jnp.int32)
        info["episode_done"] = jnp.zeros(n)
        info["episode_metrics"] = {
            "sum_reward": jnp.zeros(n),
            "length": jnp.zeros(n),
            **{k: jnp.zeros(n) for k in state.metrics},
        }
        return state.replace(info=info)

    def begin_iteration(self, state: State) -> State:
        """Before a PPO iteration: the last iteration's failures enter the EMA; the pool is refilled."""
        info = dict(state.info)
        info["bin_failures"] = update_failures(info["bin_failures"], info["bin_fail_counts"], self.tenv.cfg.sampling)
        info["bin_fail_counts"] = jnp.zeros_like(info["bin_fail_counts"])
        rng, k_pool = jax.random.split(info["wrapper_rng"])
        info["wrapper_rng"] = rng
        pool = self.pool_size(state.done.shape[0])
        if pool:
            info["pool"] = self._fresh(k_pool, info["bin_failures"], pool)
            info["pool_next"] = jnp.zeros((), jnp.int32)
        return state.replace(info=info)

    def step(self, state: State, action: jax.Array) -> State:
        n = action.shape[0]
        kept = {k: state.info[k] for k in KEEP_KEYS}
        inner = state.replace(info={k: v for k, v in state.info.items() if k not in KEEP_KEYS})
        nstate = jax.vmap(self.tenv.step)(inner, action)
        done = nstate.done > 0
        terminated = nstate.info["terminated"] > 0
        # failures by the bin where the episode ended, began or both; they enter the distribution at the next iteration
        bins = self.tenv.frame_bins
        counts = kept["bin_fail_counts"] + charged_failure_counts(
            bins[nstate.info["start_frame"]],
            bins[nstate.info["frame"]],
            terminated,
            self.tenv.num_bins,
            self.tenv.cfg.sampling.failure_bin,
        )
        rng, k_fresh = jax.random.split(kept["wrapper_rng"])
        pool_next = kept["pool_next"]
        if kept["pool"]:
            fresh, pool_next = self._take_from_pool(kept["pool"], pool_next, done, nstate.pipeline_state)
        else:
            fresh = self._fresh(k_fresh, kept["bin_failures"], n)

        def pick(new, old):
            return jmath.where_leading(done, new, old)

        pipeline_state = self.tenv.physics.restart(done, fresh["pipeline_state"], nstate.pipeline_state)
        obs = jax.tree_util.tree_map(pick, fresh["obs"], nstate.obs)
        info = dict(nstate.info)
        for key in FRESH_KEYS:
            info[key] = jax.tree_util.tree_map(pick, fresh["info"][key], nstate.info[key])
        # episode bookkeeping as brax's EpisodeWrapper does it
        prev_done = kept["episode_done"]
        em = {k: v * (1 - prev_done) for k, v in kept["episode_metrics"].items()}
        em["sum_reward"] = em["sum_reward"] + nstate.reward
        em["length"] = em["length"] + 1
        for k, v in nstate.metrics.items():
            em[k] = em[k] + v
        info.update(
            episode_metrics=em,
            episode_done=nstate.done,
            bin_failures=kept["bin_failures"],
            bin_fail_counts=counts,
            wrapper_rng=rng,
            pool=kept["pool"],
            pool_next=pool_next,
        )
        return nstate.replace(pipeline_state=pipeline_state, obs=obs, info=info)

    def _take_from_pool(self, pool: dict, pool_next: jax.Array, done: jax.Array, like) -> tuple[dict, jax.Array]:
        """The pool's next states for the envs that are done, in env order (cycling if the iteration
        needs more than the pool holds: a reused state gets its own RNG, so its noise differs)."""
        size = pool["obs"]["state"].shape[0]
        taken = pool_next + jnp.cumsum(done.astype(jnp.int32)) - 1  # running index of each env's draw
        rest = {k: v for k, v in pool.items() if k != "pipeline_state"}
        fresh = jax.tree_util.tree_map(lambda x: x[taken % size], rest)
        fresh["pipeline_state"] = self.tenv.physics.take_state(pool["pipeline_state"], taken % size, like)
        rng = jax.vmap(jax.random.fold_in)(fresh["info"]["rng"], jnp.maximum(taken, 0) // size)
        fresh["info"] = {**fresh["info"], "rng": rng}
        return fresh, pool_next + jnp.sum(done.astype(jnp.int32))
