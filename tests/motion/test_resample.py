from __future__ import annotations

import numpy as np

from egohtr_rl.motion.resample import lerp_frames, resample_human, sample_times, slerp_frames
from egohtr_rl.motion.rotations import quat_from_matrix, yaw_matrix
from egohtr_rl.motion.types import HumanMotion


def test_linear_signal_is_reproduced_exactly_at_new_rate():
    t_in = np.arange(121) / 120.0
    pos = np.stack([t_in, 2 * t_in, np.ones_like(t_in)], -1)[:, None]
    m = resample_human(HumanMotion(120.0, ("a",), pos), 50.0)
    t_out = np.arange(51) / 50.0
    assert m.fps == 50.0 and m.num_frames == 51
    np.testing.assert_allclose(m.pos_w[:, 0, 0], t_out, atol=1e-12)
    np.testing.assert_allclose(m.pos_w[:, 0, 1], 2 * t_out, atol=1e-12)


def test_slerp_halfway_between_two_yaws():
    q = quat_from_matrix(np.stack([yaw_matrix(0.0), yaw_matrix(np.pi / 2)]))
    mid = slerp_frames(q, 1.0, np.array([0.5]))
    np.testing.assert_allclose(mid[0], quat_from_matrix(yaw_matrix(np.pi / 4)), atol=1e-12)


def test_sample_times_cover_duration_and_lerp_clamps():
    assert sample_times(31, 30.0, 50.0)[-1] == 1.0
    v = np.arange(4.0)[:, None]
    np.testing.assert_allclose(lerp_frames(v, 1.0, np.array([0.0, 1.5, 3.0, 9.0]))[:, 0], [0, 1.5, 3, 3])
