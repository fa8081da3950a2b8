"""The retargeter on the shipped climbing clip: faithful to the human, physically sensible."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from egohtr_rl.motion.joint_positions import load_joint_positions
from egohtr_rl.motion.skeleton_map import load_skeleton_map
from egohtr_rl.retarget.pipeline import RetargetOptions, retarget
from egohtr_rl.robot import g1
from egohtr_rl.scene.mesh import load_mesh


@pytest.fixture(scope="module")
def smap():
    return load_skeleton_map("holosoma_mocap")


@pytest.fixture(scope="module")
def clip(smap, demo_human_path):
    human = load_joint_positions(demo_human_path, smap)
    # 2.5 s to 7.5 s: stepping up onto the first box
    return replace(human, pos_w=human.pos_w[300:900])


@pytest.fixture(scope="module")
def result(clip, smap, demo_boxes_path):
    return retarget(clip, smap, load_mesh(demo_boxes_path), progress=False)


def test_output_layout(result, clip):
    m = result.motion
    assert m.fps == 50.0 and m.num_frames == 1 + int(clip.duration_s * 50)
    assert m.joint_names == g1.actuated_joint_names() and m.body_names[0] == "pelvis"
    assert m.contact.shape == (m.num_frames, 2) and m.contact.any()
    s = result.report["scale"]
    np.testing.assert_allclose(m.terrain_transform_w, np.diag([s, s, s, 1.0]), atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(m.body_quat_w, axis=-1), 1.0, atol=1e-9)


def test_quality_on_the_climbing_clip(result):
    r = result.report
    assert 1.6 < r["human_height_m"] < 1.9
    assert r["max_penetration_mm"] <= 10.0
    assert r["joint_limit_violations"] == 0
    assert r["body_error_mm"]["mean"] <= 60.0
    assert r["foothold_error_mm"]["median"] <= 50.0
    assert r["foot_skating_mm_per_frame"]["mean"] <= 4.0


def test_feet_on_the_box_top_when_the_human_stands_on_it(result, smap, demo_boxes_path):
    """Where the scaled human's ankle is in contact above a box, the robot sole is on the scaled top."""
    from egohtr_rl.scene.heights import top_heights

    m = result.motion
    mesh_w = load_mesh(demo_boxes_path, transform=m.terrain_transform_w)
    foot = m.body_pos_w[:, m.body_index("left_ankle_roll_link")]
    ground = top_heights(mesh_w, foot[:, :2])
    on_box = m.contact[:, 0] & (ground > 0.2)
    assert on_box.sum() > 10
    sole_gap = foot[on_box, 2] - 0.035 - ground[on_box]  # ankle origin: 35 mm above the lowest capsule
    assert np.percentile(np.abs(sole_gap), 95) < 0.015 and np.all(sole_gap > -0.005)


def test_heading_option_rotates_motion_and_terrain(clip, smap, demo_boxes_path):
    short = replace(clip, pos_w=clip.pos_w[:60])
    r = retarget(short, smap, None, RetargetOptions(heading_deg=90.0), progress=False)
    pelvis = r.motion.body_quat_w[0, 0]
    yaw = np.arctan2(2 * (pelvis[0] * pelvis[3] + pelvis[1] * pelvis[2]), 1 - 2 * (pelvis[2] ** 2 + pelvis[3] ** 2))
    assert abs(np.rad2deg(yaw) - 90.0) < 10.0
    assert abs(r.motion.terrain_transform_w[0, 1]) > 0.5  # rotation in the shared transform


def test_the_report_gives_the_penetration_of_every_frame(result):
    r = result.report
    per_frame = np.array(r["penetration_mm_per_frame"])
    assert per_frame.shape == (result.motion.num_frames,) and per_frame.min() >= 0.0
    assert per_frame.max() == pytest.approx(r["max_penetration_mm"], abs=0.05)
    assert per_frame[r["max_penetration_frame"]] == per_frame.max()


def test_penetration_grows_with_the_depth_a_pose_is_sunk_into_the_floor():
    """Known solution: a standing pose lowered by d into a floor plane penetrates d deeper."""
    import mujoco

    from egohtr_rl.retarget.report import penetration_m
    from egohtr_rl.scene.mjcf import add_terrain

    spec = g1.base_spec(visual=False)
    floor = add_terrain(spec, [], floor_z_m=0.0)
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:] = g1.default_qpos(model)
    mujoco.mj_kinematics(model, data)
    lowest = min(data.geom_xpos[model.geom(n).id][2] - model.geom_size[model.geom(n).id][0] for n in g1.FOOT_GEOMS[0])
    qpos = np.tile(data.qpos, (3, 1))
    qpos[:, 2] += np.array([0.05, -0.01, -0.03]) - lowest  # soles 5 cm above, 1 cm and 3 cm below the floor
    pen = penetration_m(model, qpos, g1.TERRAIN_CONTACT_GEOMS, floor)
    # the capsules lie almost flat (their ends dip ~0.5 mm below the centre line's lowest point):
    # exact in the step between the sunk poses, within a millimetre in each
    assert pen[0] == 0.0 and pen[2] - pen[1] == pytest.approx(0.02, abs=1e-6)
    np.testing.assert_allclose(pen[1:], [0.01, 0.03], atol=1e-3)
