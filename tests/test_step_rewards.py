"""Each step's reward terms scored in plain MuJoCo (the viewer's rollout plot): known values at
known states of the flat clip."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from egohtr_rl.envs.setup import build_parts
from egohtr_rl.envs.tracking import reference_from_motion
from egohtr_rl.export.onnx_policy import REFERENCE_OUTPUTS
from egohtr_rl.export.step_rewards import StepRewards, step_scorer
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import qpos_from_motion
from egohtr_rl.train.config import load_run_config
from tests.conftest import REPO

FRAME = 120


@pytest.fixture(scope="module")
def task():
    cfg = load_run_config(REPO / "tasks" / "flat_cmu_01_01.toml")
    parts = build_parts(replace(cfg.task, pair_margin_m=0.0))
    joints = g1.actuated_joint_names(parts.model)
    ref = reference_from_motion(parts.motion, joints)
    reference = {k: np.asarray(getattr(ref, k)) for k in REFERENCE_OUTPUTS}
    scorer = step_scorer(parts.model, reference, list(g1.TRACKED_BODIES), list(joints), parts.motion, cfg.env.rewards)
    return parts, scorer, joints


def posed(parts, frame: int, dz_m: float = 0.0) -> mujoco.MjData:
    data = mujoco.MjData(parts.model)
    data.qpos[:] = qpos_from_motion(parts.motion, parts.model)[frame]
    data.qpos[2] += dz_m
    mujoco.mj_forward(parts.model, data)
    return data


def score(scorer, data, frame, action=None, last=None, force_n=(0.0, 0.0)):
    zero = np.zeros(29)
    rewards = StepRewards(scorer)
    return rewards(data, frame, zero if action is None else action, zero if last is None else last, np.array(force_n))


def test_the_reference_pose_earns_every_pose_term_in_full(task):
    parts, scorer, _ = task
    c = scorer.config
    terms = score(scorer, posed(parts, FRAME), FRAME)
    for name in ("anchor_pos", "anchor_ori", "body_pos", "body_ori", "feet_pos_w", "hands_pos_w"):
        assert terms[name] == pytest.approx(getattr(c, name), rel=1e-5), name
    assert terms["action_rate"] == 0.0 and terms["joint_limit"] == 0.0 and terms["undesired_contacts"] == 0.0


def test_a_pose_lifted_by_d_pays_the_kernels_of_d(task):
    """Every body 10 cm above the reference: world-frame terms pay exp(-d^2 / sigma^2); the body
    terms re-anchor the reference in xy and yaw only, so they see the 10 cm too; orientations stay."""
    parts, scorer, _ = task
    c, d = scorer.config, 0.1
    terms = score(scorer, posed(parts, FRAME, d), FRAME)
    kernel = lambda sigma: np.exp(-(d**2) / sigma**2)  # noqa: E731
    assert terms["anchor_pos"] == pytest.approx(c.anchor_pos * kernel(c.anchor_pos_sigma_m), rel=1e-4)
    assert terms["body_pos"] == pytest.approx(c.body_pos * kernel(c.body_pos_sigma_m), rel=1e-4)
    assert terms["feet_pos_w"] == pytest.approx(c.feet_pos_w * kernel(c.feet_pos_w_sigma_m), rel=1e-4)
    assert terms["hands_pos_w"] == pytest.approx(c.hands_pos_w * kernel(c.hands_pos_w_sigma_m), rel=1e-4)
    assert terms["body_ori"] == pytest.approx(c.body_ori, rel=1e-5)


def test_action_rate_joint_limit_and_the_contact_window(task):
    parts, scorer, joints = task
    c = scorer.config
    data = posed(parts, FRAME)
    name = "left_knee_joint"
    lower, upper = g1.soft_joint_limits(parts.model, joints)
    data.qpos[parts.model.joint(name).qposadr[0]] = upper[joints.index(name)] + 0.1
    mujoco.mj_forward(parts.model, data)
    action = np.zeros(29)
    action[joints.index("right_elbow_joint")] = 0.5
    terms = score(scorer, data, FRAME, action=action)
    assert terms["action_rate"] == pytest.approx(c.action_rate * 0.25, rel=1e-6)
    assert terms["joint_limit"] == pytest.approx(c.joint_limit * 0.1, rel=1e-4)
    # both feet loaded in every step of the window: the reward is the share of labelled contacts
    rewards = StepRewards(scorer)
    for _ in range(c.contact_window_steps):
        terms = rewards(data, FRAME, np.zeros(29), np.zeros(29), np.array([400.0, 400.0]))
    expected = c.contact * np.mean(parts.motion.contact[FRAME])
    assert terms["contact"] == pytest.approx(expected, abs=1e-6)


def test_bodies_sunk_into_the_floor_are_counted_once_each(task):
    parts, scorer, _ = task
    data = posed(parts, FRAME, -0.45)  # knees and pelvis below the floor
    terms = score(scorer, data, FRAME)
    touching = set()
    for i in range(data.ncon):
        con = data.contact[i]
        for g in con.geom:
            body = scorer.geom_penalised_body[g]
            if con.dist < 0 and body >= 0 and not scorer.reference_touch[FRAME, body]:
                touching.add(int(body))
    assert len(touching) >= 2
    assert terms["undesired_contacts"] == pytest.approx(scorer.config.undesired_contacts * len(touching))
