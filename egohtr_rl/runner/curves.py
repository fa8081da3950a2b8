"""Conv (the paper's convergence measure) on a success-rate curve, and mean ± std over seeds."""

from __future__ import annotations

import numpy as np

CONV_THRESHOLD = 0.5


def first_reaching(sr: np.ndarray, threshold: float = CONV_THRESHOLD, window: int = 3) -> int | None:
    """Index of the first evaluation where the mean SR over the last ``window`` evaluations reaches
    ``threshold`` (fewer evaluations than ``window``: all of them); None if none does."""
    sr = np.asarray(sr, float)
    for i in range(len(sr)):
        lo = max(0, i - window + 1)
        if i + 1 >= min(window, len(sr)) and sr[lo : i + 1].mean() >= threshold:
            return i
    return None


def summarize(values: list[float | None]) -> dict:
    """mean ± std over seeds of the runs that have a value, and how many do; the std of one value is
    None (a single seed shows no spread, and 0 would claim one)."""
    got = np.array([v for v in values if v is not None and np.isfinite(v)], float)
    return {
        "mean": float(got.mean()) if got.size else None,
        "std": float(got.std()) if got.size > 1 else None,
        "n": int(got.size),
        "of": len(values),
    }


def mean_std_text(mean: float | None, std: float | None, digits: int) -> str:
    """``summarize``'s mean ± std as a table cell: the mean alone where there is no std (one seed), a
    dash where there is no mean."""
    if mean is None:
        return "–"
    return f"{mean:.{digits}f}" if std is None else f"{mean:.{digits}f} ± {std:.{digits}f}"
