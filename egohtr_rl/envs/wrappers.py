"""The batched wrapper PPO trains through: adaptive start frames, resets, episode bookkeeping.

Replaces brax's EpisodeWrapper + AutoResetWrapper (which would restart every env from the same
first state): finished episodes restart at frames drawn from the adaptive bin distribution,
computed from the whole batch's failures.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import State, Wrapper

from egohtr_rl.envs.sampling import bin_bounds, bin_probabilities, sample_frames, update_failures
from egohtr_rl.envs.tracking import TrackingEnv

KEEP_KEYS = ("bin_failures", "wrapper_rng", "episode_metrics", "episode_done")


class AdaptiveStartWrapper(Wrapper):
    def __init__(self, env: TrackingEnv):
        super().__init__(env)
        self.tenv = env
        valid = np.asarray(env.valid_start)
        start, length = bin_bounds(env.frame_bins)
        self.bin_start = jnp.asarray(start, jnp.int32)
        self.bin_len = jnp.asarray(length, jnp.int32)
        self.valid_bins = jnp.asarray(np.logical_or.reduceat(valid, start))  # any valid start frame per bin

    def _sample(self, rng, failures, n):
        probs = bin_probabilities(failures, self.valid_bins, self.tenv.cfg.sampling.uniform_floor)
        return sample_frames(rng, probs, self.bin_start, self.bin_len, self.tenv.valid_start, n), probs

    @staticmethod
    def failures(state: State) -> jax.Array:
        """The smoothed per-bin failure counts the start frames are drawn from (shared by the batch)."""
        return state.info["bin_failures"][0]

    @staticmethod
    def with_failures(state: State, failures: jax.Array) -> State:
        """``state`` with its failure counts replaced, e.g. restored from a checkpoint."""
        n = state.info["bin_failures"].shape[0]
        return state.replace(info={**state.info, "bin_failures": jnp.tile(failures, (n, 1))})

    def reset(self, rng: jax.Array) -> State:
        n = rng.shape[0]
        k_frames, k_wrap = jax.random.split(rng[0])
        failures = jnp.zeros(self.tenv.num_bins)
        frames, _ = self._sample(k_frames, failures, n)
        state = jax.vmap(self.tenv.reset_at)(rng, frames)
        info = dict(state.info)
        info["bin_failures"] = jnp.tile(failures, (n, 1))
        info["wrapper_rng"] = jnp.tile(k_wrap, (n, 1))
        info["episode_done"] = jnp.zeros(n)
        info["episode_metrics"] = {"sum_reward": jnp.zeros(n), "length": jnp.zeros(n), **{k: jnp.zeros(n) for k in state.metrics}}
        return state.replace(info=info)

    def step(self, state: State, action: jax.Array) -> State:
        n = action.shape[0]
        kept = {k: state.info[k] for k in KEEP_KEYS}
        inner = state.replace(info={k: v for k, v in state.info.items() if k not in KEEP_KEYS})
        nstate = jax.vmap(self.tenv.step)(inner, action)
        done = nstate.done > 0
        terminated = nstate.info["terminated"] > 0
        # failures by the bin where the episode ended; one shared distribution for the batch
        failures = update_failures(kept["bin_failures"][0], self.tenv.frame_bins[nstate.info["frame"]], terminated, self.tenv.cfg.sampling)
        rng, k_frames = jax.random.split(kept["wrapper_rng"][0])
        frames, _ = self._sample(k_frames, failures, n)
        fresh = jax.vmap(self.tenv.reset_at)(jax.vmap(lambda k: jax.random.fold_in(k, 1))(nstate.info["rng"]), frames)

        def pick(new, old):
            mask = jnp.reshape(done, (n,) + (1,) * (new.ndim - 1))
            return jnp.where(mask, new, old)

        pipeline_state = jax.tree_util.tree_map(pick, fresh.pipeline_state, nstate.pipeline_state)
        obs = jax.tree_util.tree_map(pick, fresh.obs, nstate.obs)
        info = dict(nstate.info)
        for key in ("dr", "rng", "frame", "start_frame", "steps", "last_action", "load_history"):
            info[key] = jax.tree_util.tree_map(pick, fresh.info[key], nstate.info[key])
        # episode bookkeeping as brax's EpisodeWrapper does it
        prev_done = kept["episode_done"]
        em = {k: v * (1 - prev_done) for k, v in kept["episode_metrics"].items()}
        em["sum_reward"] = em["sum_reward"] + nstate.reward
        em["length"] = em["length"] + 1
        for k, v in nstate.metrics.items():
            em[k] = em[k] + v
        info["episode_metrics"] = em
        info["episode_done"] = nstate.done
        info["bin_failures"] = jnp.tile(failures, (n, 1))
        info["wrapper_rng"] = jnp.tile(rng, (n, 1))
        return nstate.replace(pipeline_state=pipeline_state, obs=obs, info=info)

