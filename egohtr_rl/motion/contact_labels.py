"""Per-frame foot-contact labels from height above the terrain and foot speed (a motion concept:
the retargeter labels the scaled human, the G1 motion readers label robot clips, the terrain fitter
reads the stances)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ContactOptions:
    max_height_m: float = 0.05  # foot point above its contact height
    max_speed_m_s: float = 0.35  # horizontal foot speed
    min_duration_s: float = 0.06  # shorter contact or gap runs are merged away


def foot_contact_labels(
    foot_w: np.ndarray,
    ground_z_m: np.ndarray,
    rest_height_m: float,
    fps: float,
    options: ContactOptions = ContactOptions(),
) -> np.ndarray:
    """Contact (T,) bool for one foot point: low above the ground and slow.

    foot_w: (T, 3) foot point; ground_z_m: (T,) terrain height under it; rest_height_m: the point's
    height above the ground when the foot is flat on it.
    """
    height = foot_w[:, 2] - ground_z_m - rest_height_m
    speed = np.linalg.norm(np.gradient(foot_w[:, :2], 1.0 / fps, axis=0), axis=1)
    contact = (height < options.max_height_m) & (speed < options.max_speed_m_s)
    return _remove_short_runs(contact, max(1, int(round(options.min_duration_s * fps))))


def _remove_short_runs(labels: np.ndarray, min_len: int) -> np.ndarray:
    out = labels.copy()
    for value in (False, True):  # fill short gaps first, then drop short contacts
        runs = contact_segments(out == value)
        for start, stop in runs:
            if stop - start < min_len and start > 0 and stop < len(out):
                out[start:stop] = not value
    return out


def contact_segments(labels: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the True runs."""
    padded = np.concatenate([[False], labels, [False]]).astype(int)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))
