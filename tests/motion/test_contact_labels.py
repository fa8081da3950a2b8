from __future__ import annotations

import numpy as np

from egohtr_rl.motion.contact_labels import ContactOptions, contact_segments, foot_contact_labels


def test_constructed_step_cycle():
    fps = 50.0
    t = np.arange(100)
    foot = np.zeros((100, 3))
    foot[:, 2] = 0.08  # ankle rest height
    swing = (t >= 30) & (t < 60)
    foot[swing, 2] += 0.15 * np.sin(np.pi * (t[swing] - 30) / 30)
    foot[swing, 0] = np.linspace(0, 0.6, swing.sum())
    foot[t >= 60, 0] = 0.6
    labels = foot_contact_labels(foot, np.zeros(100), 0.08, fps)
    assert labels[:28].all() and labels[62:].all()
    assert not labels[33:57].any()
    assert contact_segments(labels)[0] == (0, int(np.argmin(labels)))


def test_on_a_box_and_short_blips_are_removed():
    foot = np.zeros((60, 3))
    foot[:, 2] = 0.5 + 0.08  # standing on a 0.5 m box
    ground = np.full(60, 0.5)
    labels = foot_contact_labels(foot, ground, 0.08, 50.0)
    assert labels.all()
    foot[30, 2] += 0.3  # a one-frame tracking glitch
    assert foot_contact_labels(foot, ground, 0.08, 50.0, ContactOptions(min_duration_s=0.06)).all()
