"""The G1 model: names by lookup, PD gains from the BeyondMimic formula, the training variant."""

from __future__ import annotations

import mujoco
import numpy as np

from egohtr_rl.robot import g1

OMEGA = 2 * np.pi * 10.0


def test_gains_follow_the_armature_formula():
    gains = g1.gains()
    i = gains.joint_names.index("left_hip_pitch_joint")
    # 7520-14 armature 0.01017752 kg m^2: Kp = a w^2 = 40.18, Kd = 2 * 2 * a * w = 2.558
    np.testing.assert_allclose(gains.stiffness[i], 0.01017752004 * OMEGA**2, rtol=1e-9)
    np.testing.assert_allclose(gains.stiffness[i], 40.18, atol=0.01)
    np.testing.assert_allclose(gains.damping[i], 4 * 0.01017752004 * OMEGA, rtol=1e-9)
    ankle = gains.joint_names.index("left_ankle_pitch_joint")
    np.testing.assert_allclose(gains.armature[ankle], 2 * 0.003609725, rtol=1e-6)  # twice the 5020
    np.testing.assert_allclose(gains.action_scale[i], 0.25 * 88.0 / gains.stiffness[i])


def test_training_spec_compiles_with_position_actuators_and_sites():
    model = g1.training_spec().compile()
    gains = g1.gains()
    assert model.opt.timestep == g1.PHYSICS_DT_S and model.nu == 29
    for name in ("left_knee_joint", "waist_pitch_joint"):
        act = model.actuator(name)
        k = gains.joint_names.index(name)
        np.testing.assert_allclose(act.gainprm[0], gains.stiffness[k])
        np.testing.assert_allclose(act.biasprm[:3], [0, -gains.stiffness[k], -gains.damping[k]])
    for site in ("left_foot", "right_foot", "left_toe", "right_heel", "left_palm", "right_palm"):
        assert model.site(site).id >= 0
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("default").id)
    mujoco.mj_kinematics(model, data)
    # the default pose stands: soles within 1 cm of the ground
    assert abs(data.site("left_foot").xpos[2]) < 0.01 and abs(data.site("right_foot").xpos[2]) < 0.01


def test_names_and_orders():
    joints = g1.actuated_joint_names()
    assert len(joints) == 29 and set(joints) == set(g1.SDK_JOINT_ORDER)
    bodies = g1.body_names()
    assert bodies[0] == "pelvis" and len(bodies) == 30 and "torso_link" in bodies
    q = g1.default_qpos()
    assert q[g1.kinematic_model().joint("left_knee_joint").qposadr[0]] == 0.669
