from dataclasses import replace
from pathlib import Path

import numpy as np

from egohtr_rl.g1motion.foot_contacts import derive_foot_contacts
from egohtr_rl.g1motion.robot_io import read_npz
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import motion_from_qpos
from egohtr_rl.scene.mesh import load_mesh

DEMO = Path(__file__).resolve().parents[2] / "assets" / "demo"


def test_derived_labels_agree_with_the_demo_clips_human_labels():
    motion = read_npz(DEMO / "climb_box_up_g1.npz")
    terrain_w = load_mesh(DEMO / "climb_boxes.obj", transform=motion.terrain_transform_w)
    derived = derive_foot_contacts(motion, terrain_w)
    agree = (derived == motion.contact).all(axis=1).mean()
    assert agree >= 0.9, agree
    # without the boxes, feet standing on them are not in contact with the floor
    on_floor_only = derive_foot_contacts(replace(motion, contact=np.zeros_like(motion.contact)))
    assert (on_floor_only == motion.contact).all(axis=1).mean() < agree


def test_lifted_foot_is_swing_and_planted_still_foot_is_contact():
    model = g1.kinematic_model()
    qpos = np.tile(g1.default_qpos(model), (50, 1))  # 1 s standing still at 50 fps
    qpos[:, model.joint("left_hip_pitch_joint").qposadr[0]] = -0.8
    qpos[:, model.joint("left_knee_joint").qposadr[0]] = 1.2  # left foot lifted, right planted
    contact = derive_foot_contacts(motion_from_qpos(qpos, 50.0, model=model))
    assert not contact[:, 0].any()
    assert contact[:, 1].all()


def test_a_fast_sliding_foot_at_floor_height_is_not_contact():
    model = g1.kinematic_model()
    qpos = np.tile(g1.default_qpos(model), (50, 1))
    qpos[:, 0] = np.linspace(0.0, 1.0, 50)  # root and both feet slide at 1 m/s
    assert not derive_foot_contacts(motion_from_qpos(qpos, 50.0, model=model)).any()
