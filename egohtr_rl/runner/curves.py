"""Max SR and Conv (the paper's convergence measure) from a run's success-rate curve."""

from __future__ import annotations

import numpy as np

CONV_THRESHOLD = 0.5


def max_sr(sr: np.ndarray) -> float:
    return float(np.max(sr)) if len(sr) else float("nan")


def first_reaching(sr: np.ndarray, threshold: float = CONV_THRESHOLD, window: int = 3) -> int | None:
    """Index of the first evaluation where the mean SR over the last ``window`` evaluations reaches
    ``threshold`` (fewer evaluations than ``window``: all of them); None if none does."""
    sr = np.asarray(sr, float)
    for i in range(len(sr)):
        lo = max(0, i - window + 1)
        if i + 1 >= min(window, len(sr)) and sr[lo : i + 1].mean() >= threshold:
            return i
    return None


def conv_steps(steps: np.ndarray, sr: np.ndarray, window: int = 3, threshold: float = CONV_THRESHOLD) -> float | None:
    """Env steps at ``first_reaching`` (the paper's Conv); None for a run that never gets there
    (reported as such, not dropped)."""
    i = first_reaching(sr, threshold, window)
    return None if i is None else float(np.asarray(steps, float)[i])


def summarize(values: list[float | None]) -> dict:
    """mean ± std over seeds of the runs that have a value, and how many do."""
    got = np.array([v for v in values if v is not None and np.isfinite(v)], float)
    return {
        "mean": float(got.mean()) if got.size else None,
        "std": float(got.std()) if got.size else None,
        "n": int(got.size),
        "of": len(values),
    }
