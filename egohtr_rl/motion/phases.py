"""A clip's support phases from its foot-contact labels: the runs of frames with the same feet down
(both, left, right, or none: a flight), to say where in a motion something happens, such as which
jump an evaluation's falls follow."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# (left down, right down) -> the support's name
SUPPORTS = {(True, True): "both", (True, False): "left", (False, True): "right", (False, False): "flight"}


@dataclass(frozen=True)
class SupportPhase:
    support: str  # "both", "left", "right" or "flight"
    index: int  # 1 for the clip's first run of this support, 2 for its second, ...
    start_frame: int
    stop_frame: int  # exclusive

    @property
    def name(self) -> str:
        return f"{self.support} {self.index}"


def support_phases(contact: np.ndarray) -> tuple[SupportPhase, ...]:
    """The runs of ``contact`` (T, 2) labels (left, right; above 0.5 is down), in order: together they
    cover frames 0 .. T-1 once."""
    contact = np.asarray(contact)
    if contact.ndim != 2 or contact.shape[1] != 2 or len(contact) == 0:
        raise ValueError(f"contact labels: expected a (T, 2) array with T >= 1, got shape {contact.shape}")
    down = contact > 0.5
    starts = np.concatenate([[0], np.flatnonzero((down[1:] != down[:-1]).any(axis=1)) + 1])
    stops = np.concatenate([starts[1:], [len(down)]])
    seen: dict[str, int] = {}
    phases = []
    for start, stop in zip(starts.tolist(), stops.tolist()):
        support = SUPPORTS[(bool(down[start, 0]), bool(down[start, 1]))]
        seen[support] = seen.get(support, 0) + 1
        phases.append(SupportPhase(support, seen[support], start, stop))
    return tuple(phases)


def phase_at(phases: tuple[SupportPhase, ...], frame: int) -> SupportPhase:
    """The phase holding ``frame``; a frame past the clip's end is in its last phase."""
    for phase in phases:
        if frame < phase.stop_frame:
            return phase
    return phases[-1]
