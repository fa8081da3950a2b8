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


@dataclass(frozen=True)
class SamplingConfig:
    bin_s: float = 1.0
    uniform_floor: float = 0.1  # lambda
    smoothing: float = 0.1  # EMA factor for failure counts per update
    kernel: tuple[float, ...] = (0.5, 0.3, 0.2)  # a failure in bin b counts for b, b-1, b-2 (its lead-up)


def bin_of_frames(num_frames: int, fps: float, bin_s: float) -> np.ndarray:
    return (np.arange(num_frames) / fps // bin_s).astype(np.int32)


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


def update_failures(failures: jnp.ndarray, started_bins: jnp.ndarray, failed: jnp.ndarray, cfg: SamplingConfig) -> jnp.ndarray:
    """EMA of per-bin failure counts from this batch: ``started_bins`` (N,) bin of each episode's
    current frame, ``failed`` (N,) bool terminations; the count is spread backwards by ``kernel``."""
    counts = jnp.zeros(failures.shape[0]).at[started_bins].add(failed.astype(jnp.float32))
    spread = sum(w * jnp.concatenate([counts[i:], jnp.zeros(i)]) for i, w in enumerate(cfg.kernel))
    return (1.0 - cfg.smoothing) * failures + cfg.smoothing * spread


def sample_frames(rng: jax.Array, probs: jnp.ndarray, bin_start: jnp.ndarray, bin_len: jnp.ndarray, valid_frame: jnp.ndarray, n: int) -> jnp.ndarray:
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
