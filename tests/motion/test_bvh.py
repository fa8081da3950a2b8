"""BVH: hand-written files with forward kinematics computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from egohtr_rl.errors import InputError
from egohtr_rl.motion.bvh import load_bvh, parse_bvh
from tests.conftest import SHARED_BVH, write_bvh

# Root with position + ZXY rotation channels, one child with XYZ rotations, one end site.
HIER = """
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 100 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT Head
    {
      OFFSET 0 50 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 20 0
      }
    }
  }
}
"""


def test_fk_matches_hand_computation_and_converts_y_up_cm(tmp_path):
    # frame 0: rest pose with the root at (1, 2, 3) cm; 170 units tall
    # frame 1: root yaw +90 deg about y (the file's up axis), spine +90 deg about its x axis
    frames = np.array([[1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0], [0, 100, 0, 0, 0, 90, 90, 0, 0, 0, 0, 0]], float)
    path = write_bvh(tmp_path / "a.bvh", HIER, frames)
    m = load_bvh(path, unit="cm", up="y")
    assert m.joint_names == ("Hips", "Spine", "Head")
    assert m.fps == 30.0
    # y-up (x, y, z) -> z-up (x, -z, y), centimetres -> metres
    np.testing.assert_allclose(m.pos_w[0, 0], [0.01, -0.03, 0.02], atol=1e-9)
    np.testing.assert_allclose(m.pos_w[0, 2], [0.01, -0.03, 1.52], atol=1e-9)
    # frame 1, file axes: R_root = Ry(90), R_spine = Rx(90); spine = (0,100,0) + Ry(90)(0,100,0)
    # = (0,200,0); head = spine + Ry(90) Rx(90) (0,50,0) = (0,200,0) + Ry(90)(0,0,50) = (50,200,0)
    np.testing.assert_allclose(m.pos_w[1, 1], [0.0, 0.0, 2.0], atol=1e-9)
    np.testing.assert_allclose(m.pos_w[1, 2], [0.5, 0.0, 2.0], atol=1e-9)
    # the head's world rotation, z-up: A Ry(90) Rx(90) with A the y-up -> z-up rotation
    from egohtr_rl.motion.rotations import axis_angle_matrix, matrix_from_quat
    from egohtr_rl.motion.units import Y_UP_TO_Z_UP

    expected = Y_UP_TO_Z_UP @ axis_angle_matrix([0, 1, 0], np.pi / 2) @ axis_angle_matrix([1, 0, 0], np.pi / 2)
    np.testing.assert_allclose(matrix_from_quat(m.quat_w[1, 2]), expected, atol=1e-9)


def test_unit_and_up_detection(tmp_path):
    frames = np.zeros((3, 12))
    m = load_bvh(write_bvh(tmp_path / "cm.bvh", HIER, frames))  # 170 units tall, y-up -> cm
    np.testing.assert_allclose(m.pos_w[0, 2], [0, 0, 1.5], atol=1e-9)
    z_up = (
        HIER.replace("OFFSET 0 100 0", "OFFSET 0 0 1.0")
        .replace("OFFSET 0 50 0", "OFFSET 0 0 0.5")
        .replace("OFFSET 0 20 0", "OFFSET 0 0 0.2")
    )
    m = load_bvh(write_bvh(tmp_path / "m.bvh", z_up, frames))  # 1.7 tall along z -> metres, z-up
    np.testing.assert_allclose(m.pos_w[0, 2], [0, 0, 1.5], atol=1e-9)


@pytest.mark.skipif(not SHARED_BVH.is_file(), reason="shared CMU BVH not present")
def test_cmu_bvh_detected_as_cmu_units_y_up():
    m = load_bvh(SHARED_BVH)
    assert m.num_frames == 2752 and m.fps == 120.0 and len(m.joint_names) == 31
    head = m.joint("Head")[0, 2] - m.joint("LeftToeBase")[0, 2]
    assert 1.2 < head < 1.8  # metres, z-up


@pytest.mark.parametrize(
    ("mutate", "needle"),
    [
        (lambda s: s.replace("Frame Time:", "Frame Tim:"), "MOTION"),
        (lambda s: s.rsplit("\n", 2)[0] + "\n", "expected 2 frames"),
        (
            lambda s: s.replace("Zrotation Xrotation Yrotation\n      End", "Qrotation Xrotation Yrotation\n      End"),
            "unknown channel",
        ),
        (lambda s: "HELLO\n" + s, "not a BVH"),
        (
            lambda s: s.replace(
                "0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 "
                "0.000000\n",
                "0 0 0 0 0 0 0 0 0 0 0 x\n",
                1,
            ),
            "non-numeric",
        ),
    ],
)
def test_bad_bvh_names_file_and_field(tmp_path, mutate, needle):
    path = write_bvh(tmp_path / "bad.bvh", HIER, np.zeros((2, 12)))
    path.write_text(mutate(path.read_text()))
    with pytest.raises(InputError) as err:
        load_bvh(path, unit="cm")
    assert str(path) in str(err.value) and needle in str(err.value)


def test_implausible_height_for_stated_unit(tmp_path):
    path = write_bvh(tmp_path / "a.bvh", HIER, np.zeros((2, 12)))
    with pytest.raises(InputError, match="implausible"):
        load_bvh(path, unit="m")  # 170 m tall


def test_parse_keeps_channel_order(tmp_path):
    skel, fps, data = parse_bvh(write_bvh(tmp_path / "a.bvh", HIER, np.zeros((2, 12)), frame_time=1 / 120))
    assert skel.channels[0][3:] == ("Zrotation", "Xrotation", "Yrotation")
    assert skel.parents == (-1, 0, 1) and fps == 120.0 and data.shape == (2, 12)


def test_sibling_after_an_end_site_gets_the_right_parent(tmp_path):
    hier = """
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 3 Xposition Yposition Zposition
  JOINT Hand
  {
    OFFSET 0 100 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT Finger
    {
      OFFSET 10 0 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      End Site
      {
        OFFSET 5 0 0
      }
    }
    JOINT Thumb
    {
      OFFSET 0 0 10
      CHANNELS 3 Zrotation Yrotation Xrotation
      End Site
      {
        OFFSET 0 70 0
      }
    }
  }
  JOINT Leg
  {
    OFFSET 0 -10 0
    CHANNELS 3 Zrotation Yrotation Xrotation
  }
}
"""
    skel, _, _ = parse_bvh(write_bvh(tmp_path / "s.bvh", hier, np.zeros((2, 15))))
    assert skel.names == ("Hips", "Hand", "Finger", "Thumb", "Leg")
    assert skel.parents == (-1, 0, 1, 1, 0)
