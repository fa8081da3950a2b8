"""Support phases from foot-contact labels: the runs of frames with the same feet down."""

from __future__ import annotations

import re

import numpy as np
import pytest

from egohtr_rl.motion.phases import SUPPORTS, SupportPhase, phase_at, support_phases
from tests.conftest import DEMO

# (left, right) per frame: both 0-2, left 3-4, flight 5-6, right 7, both 8-9
LABELS = np.array([[1, 1]] * 3 + [[1, 0]] * 2 + [[0, 0]] * 2 + [[0, 1]] + [[1, 1]] * 2, float)


def test_the_runs_of_a_known_labelling_with_their_names():
    phases = support_phases(LABELS)
    assert phases == (
        SupportPhase("both", 1, 0, 3),
        SupportPhase("left", 1, 3, 5),
        SupportPhase("flight", 1, 5, 7),
        SupportPhase("right", 1, 7, 8),
        SupportPhase("both", 2, 8, 10),
    )
    assert [p.name for p in phases] == ["both 1", "left 1", "flight 1", "right 1", "both 2"]
    # labels above 0.5 are down, whatever their type
    assert support_phases(LABELS * 0.8) == phases and support_phases(LABELS > 0) == phases
    assert support_phases(LABELS * 0.4) == (SupportPhase("flight", 1, 0, 10),)


def test_the_frame_of_each_phase_and_past_the_end():
    phases = support_phases(LABELS)
    assert [phase_at(phases, f).name for f in range(10)] == ["both 1"] * 3 + ["left 1"] * 2 + ["flight 1"] * 2 + [
        "right 1"
    ] + ["both 2"] * 2
    assert phase_at(phases, 10) == phase_at(phases, 500) == phases[-1]


def test_the_phases_of_the_demo_clip_cover_it_once_with_constant_labels():
    contact = np.load(DEMO / "climb_box_up_g1.npz")["contact"]
    phases = support_phases(contact)
    covered = np.concatenate([np.arange(p.start_frame, p.stop_frame) for p in phases])
    np.testing.assert_array_equal(covered, np.arange(len(contact)))
    down = contact > 0.5
    for p in phases:
        (state,) = {tuple(row) for row in down[p.start_frame : p.stop_frame].tolist()}
        assert SUPPORTS[state] == p.support
    assert all(tuple(down[a.stop_frame - 1]) != tuple(down[b.start_frame]) for a, b in zip(phases, phases[1:]))
    assert len(phases) > 4  # the climb steps one foot after the other


@pytest.mark.parametrize("shape", [(10,), (10, 3), (0, 2)])
def test_labels_of_another_shape_are_refused(shape):
    expected = f"contact labels: expected a (T, 2) array with T >= 1, got shape {shape}"
    with pytest.raises(ValueError, match=re.escape(expected)):
        support_phases(np.zeros(shape))
