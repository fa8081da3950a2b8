"""Adaptive start-frame sampling over 1 s bins (BeyondMimic), with a proper uniform floor.

p = smoothed failure counts per bin, normalised; p' = (1 - floor) p + floor / B, so the floor's
weight does not depend on the number of envs. Bins without a valid (penetration-free) start
frame get probability 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from egohtr_rl.errors import ConfigFieldError


@dataclass(frozen=True)
class SamplingConfig:
    bin_s: float = 1.0
    uniform_floor: float = 0.1  # lambda
    # EMA factor applied once per PPO iteration to that iteration's failure counts: a bin's failures
    # weigh (1 - smoothing)^k after k iterations (memory ~ 1 / smoothing = 10 iterations, 240 env steps)
    smoothing: float = 0.1
    kernel: tuple[float, ...] = (0.5, 0.3, 0.2)  # a failure in bin b counts for b, b-1, b-2 (its lead-up)
    # which bin a failure counts for: "end", where the episode ended (BeyondMimic); "start", where it
    # began (a fall that long drift caused is charged to the starts that drifted, not to the fall's bin);
    # "both", half to each (the fall's bin keeps training the hard segment from the reference's states,
    # the start bins the approach to it)
    failure_bin: str = "end"
    # fresh start states computed once per iteration, as a fraction of the batch; finished episodes
    # take the next one (0: compute a reset for every env at every step and keep those that ended)
    reset_pool_fraction: float = 1.0
    # share of the fresh starts put at the clip's first valid frame, the one the noisy evaluation starts
    # from, whatever the bins' weights (0: every start drawn from the bins; the adaptive sampler gave the
    # demo's first bin 5.7 % of the starts, docs/results/demo_fixes/)
    first_frame_share: float = 0.0


FAILURE_BINS = ("end", "start", "both")


class SamplingError(ConfigFieldError):
    """A sampling option out of range, at ``field`` of the env config."""


def check_sampling(cfg: SamplingConfig) -> None:
    if cfg.failure_bin not in FAILURE_BINS:
        raise SamplingError(
            "env.sampling.failure_bin", f"expected one of {', '.join(map(repr, FAILURE_BINS))}, got {cfg.failure_bin!r}"
        )
    if not 0.0 <= cfg.first_frame_share <= 1.0:
        raise SamplingError(
            "env.sampling.first_frame_share", f"expected a share in [0, 1], got {cfg.first_frame_share!r}"
        )


def bin_of_frames(num_frames: int, fps: float, bin_s: float) -> np.ndarray:
    """The bin of each frame; a bin of a whole number of frames holds exactly that many (no float
    rounding: at 50 fps, frame 3 / 50 // 0.02 would give bin 2, leaving a bin empty)."""
    per_bin = fps * bin_s
    if abs(per_bin - round(per_bin)) < 1e-6:
        return (np.arange(num_frames) // max(round(per_bin), 1)).astype(np.int32)
    return np.floor(np.arange(num_frames) / per_bin + 1e-9).astype(np.int32)


def bin_bounds(frame_bins: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first frame, number of frames) of each bin, from the bin of every frame (contiguous bins)."""
    _, start, length = np.unique(np.asarray(frame_bins), return_index=True, return_counts=True)
    return start, length


def bin_probabilities(failures: jnp.ndarray, valid_bins: jnp.ndarray, floor: float) -> jnp.ndarray:
    """failures (B,) >= 0, valid_bins (B,) bool -> probabilities (B,)."""
    f = jnp.where(valid_bins, failures, 0.0)
    total = f.sum()
    p = jnp.where(total > 0, f / jnp.maximum(total, 1e-12), valid_bins / valid_bins.sum())
    p = (1.0 - floor) * p + floor * valid_bins / valid_bins.sum()
    return p / p.sum()


def bin_failure_counts(bins: jnp.ndarray, failed: jnp.ndarray, num_bins: int, weight: float = 1.0) -> jnp.ndarray:
    """(num_bins,) terminations per bin, each counted ``weight``: ``bins`` (N,) the bin charged for each
    episode, ``failed`` (N,) bool."""
    return jnp.zeros(num_bins).at[bins].add(weight * failed.astype(jnp.float32))


def charged_failure_counts(
    start_bins: jnp.ndarray, end_bins: jnp.ndarray, failed: jnp.ndarray, num_bins: int, failure_bin: str
) -> jnp.ndarray:
    """(num_bins,) this step's failures by ``failure_bin``: at the bin where each episode ended, where
    it began, or half at each ("both")."""
    if failure_bin == "end":
        return bin_failure_counts(end_bins, failed, num_bins)
    if failure_bin == "start":
        return bin_failure_counts(start_bins, failed, num_bins)
    return bin_failure_counts(start_bins, failed, num_bins, 0.5) + bin_failure_counts(end_bins, failed, num_bins, 0.5)


def update_failures(failures: jnp.ndarray, counts: jnp.ndarray, cfg: SamplingConfig) -> jnp.ndarray:
    """One EMA step of the per-bin failure estimate from ``counts`` (one PPO iteration's terminations
    per bin), each count spread backwards over the bins before it by ``kernel``."""
    spread = sum(w * jnp.concatenate([counts[i:], jnp.zeros(i)]) for i, w in enumerate(cfg.kernel))
    return (1.0 - cfg.smoothing) * failures + cfg.smoothing * spread


def sample_frames(
    rng: jax.Array, probs: jnp.ndarray, bin_start: jnp.ndarray, bin_len: jnp.ndarray, valid_frame: jnp.ndarray, n: int
) -> jnp.ndarray:
    """Draw ``n`` start frames: a bin by ``probs``, then a uniform valid frame inside it."""
    k1, k2 = jax.random.split(rng)
    bins = jax.random.choice(k1, probs.shape[0], shape=(n,), p=probs)
    u = jax.random.uniform(k2, (n,))
    frame = bin_start[bins] + jnp.floor(u * bin_len[bins]).astype(jnp.int32)
    # step forward to the next valid frame inside the clip (valid frames are dense in valid bins)
    num = valid_frame.shape[0]
    idx = jnp.clip(frame[:, None] + jnp.arange(64)[None], 0, num - 1)
    ok = valid_frame[idx]
    first = jnp.argmax(ok, axis=1)
    return jnp.where(ok.any(axis=1), idx[jnp.arange(n), first], frame)


def with_first_frame_share(rng: jax.Array, frames: jnp.ndarray, first_frame: int, share: float) -> jnp.ndarray:
    """``frames`` (N,) with each entry replaced by ``first_frame``, independently, with probability ``share``."""
    return jnp.where(jax.random.uniform(rng, frames.shape) < share, jnp.int32(first_frame), frames)
