"""Random velocity pushes in training episodes (env.pushes, BeyondMimic's push_robot): when they come,
what they add to the root's velocity, and that evaluation never pushes."""

from __future__ import annotations

from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egohtr_rl.envs import jmath
from egohtr_rl.envs.config import EnvConfig, TerminationConfig
from egohtr_rl.envs.pushes import PushConfig, PushError, check_pushes, push_velocity_w, steps_to_next_push
from egohtr_rl.envs.setup import build_parts
from egohtr_rl.envs.tracking import TrackingEnv
from egohtr_rl.errors import InputError
from egohtr_rl.robot import g1
from egohtr_rl.tasks import load_task
from egohtr_rl.train.config import load_run_config
from tests.conftest import REPO

NEVER_FALLS = TerminationConfig(anchor_height_m=5.0, gravity_z=3.0, end_effector_height_m=1e3)


def test_push_timing_and_size_stay_in_their_ranges():
    cfg = PushConfig(enabled=True)
    keys = jax.random.split(jax.random.PRNGKey(0), 400)
    steps = np.asarray(jax.vmap(lambda k: steps_to_next_push(k, cfg, 0.02))(keys))
    assert steps.dtype == np.int32 and steps.min() >= 50 and steps.max() <= 150  # 1-3 s at 50 Hz
    assert steps.max() - steps.min() > 80  # spread over the interval, not one value
    lin, ang = (np.asarray(a) for a in jax.vmap(lambda k: push_velocity_w(k, cfg))(keys))
    assert (np.abs(lin) <= np.array([0.5, 0.5, 0.2]) + 1e-6).all()
    assert (np.abs(ang) <= np.array([0.52, 0.52, 0.78]) + 1e-6).all()
    assert np.abs(lin[:, 0]).max() > 0.45 and np.abs(ang[:, 2]).max() > 0.7
    assert int(steps_to_next_push(keys[0], replace(cfg, interval_s=(0.001, 0.001)), 0.02)) == 1  # never 0


@pytest.mark.parametrize(
    ("cfg", "field"),
    [
        (PushConfig(interval_s=(0.0, 1.0)), "env.pushes.interval_s"),
        (PushConfig(interval_s=(2.0, 1.0)), "env.pushes.interval_s"),
        (PushConfig(ang_vel_rad_s=(0.5, 0.5)), "env.pushes.ang_vel_rad_s"),
        (PushConfig(lin_vel_z_m_s=-0.1), "env.pushes.lin_vel_z_m_s"),
    ],
)
def test_bad_push_options_name_their_field(cfg, field):
    with pytest.raises(PushError) as err:
        check_pushes(cfg)
    assert err.value.field == field


def test_a_task_file_turns_pushes_on_and_a_bad_interval_is_an_input_error(tmp_path):
    task = (REPO / "tasks" / "flat_cmu_01_01.toml").read_text()
    good = tmp_path / "pushed.toml"
    good.write_text(task.replace("../", str(REPO) + "/") + "\n[env.pushes]\nenabled = true\ninterval_s = [0.5, 1.5]\n")
    cfg = load_run_config(good)
    assert cfg.env.pushes == PushConfig(enabled=True, interval_s=(0.5, 1.5))
    with pytest.raises(InputError, match=r"env\.pushes\.interval_s.*0 < min <= max"):
        load_run_config(good, {"env": {"pushes": {"interval_s": [1.0, 0.5]}}}, "--set")


@pytest.fixture(scope="module")
def pushed_env():
    parts = build_parts(load_task(REPO / "tasks" / "flat_cmu_01_01.toml"))
    pushes = PushConfig(enabled=True, interval_s=(0.1, 0.1))  # every 5 control steps
    cfg = EnvConfig(terminations=NEVER_FALLS, pushes=pushes, physics="native")
    return TrackingEnv(parts.model, parts.motion, parts.heightmap, parts.valid_start, cfg)


@pytest.mark.slow
def test_a_due_push_adds_its_draw_to_the_root_velocity_and_evaluation_never_pushes(pushed_env):
    env = pushed_env
    zero = jnp.zeros(env.action_size)
    state = env.reset_at(jax.random.PRNGKey(1), 30)
    assert int(state.info["push_in_steps"]) == 5
    qvel_in = []
    for _ in range(6):
        data0, _ = env.physics_inputs(state, zero)
        qvel_in.append(np.asarray(data0.qvel) - np.asarray(state.pipeline_state.qvel))
        due = int(state.info["push_in_steps"]) <= 1
        if due:  # the push this step: the draw from the step's key, angular part in the body frame
            key = jax.random.fold_in(state.info["rng"], 7)
            lin_w, ang_w = push_velocity_w(jax.random.split(key)[0], env.cfg.pushes)
            ang_b = jmath.quat_rotate_inv(state.pipeline_state.qpos[3:7], ang_w)
            np.testing.assert_allclose(qvel_in[-1][:3], np.asarray(lin_w), atol=1e-6)
            np.testing.assert_allclose(qvel_in[-1][3:6], np.asarray(ang_b), atol=1e-6)
        before = int(state.info["push_in_steps"])
        state = env.step(state, zero)
        assert int(state.info["push_in_steps"]) == (5 if due else before - 1)
    # four steps without a push (nothing added), then the push, then none again
    assert [bool(np.abs(d).max() > 1e-4) for d in qvel_in] == [False] * 4 + [True, False]
    np.testing.assert_array_equal(qvel_in[0][6:], 0.0)  # joints are never pushed
    assert np.abs(qvel_in[4][:2]).max() > 1e-3
    # the evaluation's reset (push_scale 0): the countdown runs, the velocity is never touched
    state = env.reset_at(jax.random.PRNGKey(1), 30, 1.0, 1.0, 0.0)
    for _ in range(6):
        data0, _ = env.physics_inputs(state, zero)
        np.testing.assert_array_equal(np.asarray(data0.qvel), np.asarray(state.pipeline_state.qvel))
        state = env.step(state, zero)


def test_pushes_are_off_by_default():
    assert not EnvConfig().pushes.enabled and g1.CONTROL_DT_S == 0.02
