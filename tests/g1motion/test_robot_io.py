"""G1 motion files: npz and LAFAN1-G1 CSV round trips, joint order by name."""

from __future__ import annotations

import numpy as np
import pytest

from egohtr_rl.errors import InputError
from egohtr_rl.g1motion.robot_io import read_lafan_csv, read_npz, write_lafan_csv, write_npz
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import motion_from_qpos


@pytest.fixture(scope="module")
def motion():
    model = g1.kinematic_model()
    rng = np.random.default_rng(0)
    qpos = np.tile(g1.default_qpos(model), (6, 1))
    qpos[:, 0] = np.linspace(0, 0.5, 6)
    qpos[:, 7:] += rng.normal(size=(6, model.nq - 7)) * 0.05
    contact = np.zeros((6, 2), bool)
    contact[:3, 0] = True
    return motion_from_qpos(qpos, 50.0, contact=contact, terrain_transform_w=np.diag([0.8, 0.8, 0.8, 1.0]))


def test_npz_round_trip_keeps_everything(motion, tmp_path):
    write_npz(tmp_path / "m.npz", motion)
    back = read_npz(tmp_path / "m.npz")
    assert back.joint_names == motion.joint_names and back.body_names == motion.body_names
    assert back.fps == 50.0 and back.contact.tolist() == motion.contact.tolist()
    np.testing.assert_allclose(back.body_pos_w, motion.body_pos_w, atol=1e-6)
    np.testing.assert_allclose(back.terrain_transform_w, motion.terrain_transform_w)
    with np.load(tmp_path / "m.npz") as raw:
        for key in ("fps", "joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w"):
            assert key in raw.files


def test_csv_round_trip_uses_sdk_order_by_name(motion, tmp_path):
    write_lafan_csv(tmp_path / "m.csv", motion)
    rows = np.loadtxt(tmp_path / "m.csv", delimiter=",")
    assert rows.shape == (6, 36)
    knee = g1.SDK_JOINT_ORDER.index("right_knee_joint")
    np.testing.assert_allclose(
        rows[:, 7 + knee], motion.joint_pos[:, motion.joint_names.index("right_knee_joint")], atol=1e-6
    )
    np.testing.assert_allclose(rows[:, 6], motion.root_quat_w[:, 0], atol=1e-6)  # qw last
    back = read_lafan_csv(tmp_path / "m.csv", fps=50.0)
    np.testing.assert_allclose(back.body_pos_w, motion.body_pos_w, atol=1e-5)


def test_reorder_is_by_name():
    rev = tuple(reversed(g1.SDK_JOINT_ORDER))
    values = np.arange(29.0)
    out = g1.reorder(values, g1.SDK_JOINT_ORDER, rev)
    assert out[0] == 28.0 and out[-1] == 0.0


def test_npz_without_names_and_bad_csv(tmp_path):
    np.savez(tmp_path / "bm.npz", fps=[50], joint_pos=np.zeros((3, 29)))
    with pytest.raises(InputError, match="'joint_vel'"):
        read_npz(tmp_path / "bm.npz")
    (tmp_path / "bad.csv").write_text("1,2,3\n4,5,6\n")
    with pytest.raises(InputError, match="36 columns"):
        read_lafan_csv(tmp_path / "bad.csv")
