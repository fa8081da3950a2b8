"""MuJoCo's C physics behind the env (``env.physics = "native"``): it steps as plain MuJoCo does, keeps
each env's solver warmstart, runs the hardware variant's gains and friction, and lands where MJX's JAX
implementation lands from the same starts under the same actions."""

from __future__ import annotations

import copy
from dataclasses import replace

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from egohtr_rl.envs.config import EnvConfig, HardwareConfig
from egohtr_rl.envs.native import Actuation, NativeSim
from egohtr_rl.envs.physics import PhysicsError, check_physics
from egohtr_rl.envs.setup import build_parts
from egohtr_rl.envs.tracking import TrackingEnv, with_solver_options
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import qpos_from_motion
from egohtr_rl.train.config import load_run_config
from tests.conftest import REPO

# its parity fixture compiles MJX on the flat clip and on the demo boxes
pytestmark = pytest.mark.slow(suite_s=20)  # each of its tests

FLAT = REPO / "tasks" / "flat_cmu_01_01.toml"
DEMO = REPO / "tasks" / "climb_box_up.toml"
NUM_ENVS = 6
CONTROL_STEPS = 50  # 1 s of control at 50 Hz


@pytest.fixture(scope="module")
def flat():
    cfg = load_run_config(FLAT)
    return cfg, build_parts(cfg.task)


def native_env(cfg, parts, **env_changes) -> TrackingEnv:
    return TrackingEnv(
        parts.model, parts.motion, parts.heightmap, parts.valid_start, replace(cfg.env, physics="native", **env_changes)
    )


def test_a_control_step_is_four_plain_mujoco_steps_and_keeps_the_warmstart(flat):
    """Native envs reset at reference frames and stepped three control steps land where the same
    steps of one MjData in plain MuJoCo (float64, never reset) land: the state crosses to JAX in
    float32 each step, and the warmstart crosses with it."""
    cfg, parts = flat
    env = native_env(cfg, parts, native_threads=2)
    frames = np.array([10, 120, 300])
    reset = jax.jit(jax.vmap(lambda k, f: env.reset_at(k, f, noise_scale=0.0, hardware_scale=0.0, push_scale=0.0)))
    state = reset(jax.random.split(jax.random.PRNGKey(0), 3), jnp.asarray(frames))
    start = jax.device_get(state.pipeline_state)
    np.testing.assert_array_equal(start.qacc_warmstart, 0.0)  # a reset starts the solver cold, as mjx.make_data
    actions = 0.2 * jax.random.normal(jax.random.PRNGKey(1), (3, 3, env.action_size))
    step = jax.jit(jax.vmap(env.step))
    for a in actions:
        state = step(state, a)
    model, data = env.mj_model, mujoco.MjData(env.mj_model)
    for i in range(3):
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = start.qpos[i], start.qvel[i]
        for a in np.asarray(actions[:, i]):
            data.ctrl[:] = np.asarray(env.default_joint_pos) + np.asarray(env.action_scale) * a
            for _ in range(g1.DECIMATION):
                mujoco.mj_step(model, data)
        got = jax.device_get(jax.tree_util.tree_map(lambda x: x[i], state.pipeline_state))
        np.testing.assert_allclose(got.qpos, data.qpos, atol=2e-4)
        np.testing.assert_allclose(got.qvel, data.qvel, atol=2e-2, rtol=1e-3)
        np.testing.assert_allclose(got.qacc_warmstart, data.qacc_warmstart, atol=1.0, rtol=1e-2)
        assert np.abs(got.qacc_warmstart).max() > 1.0  # the solver's last acceleration, carried to the next step
        np.testing.assert_allclose(got.xpos, data.xpos, atol=2e-4)
        np.testing.assert_allclose(got.sensordata, data.sensordata, rtol=2e-3, atol=0.5)


def test_an_env_whose_physics_blows_up_ends_its_episode_as_on_mjx(flat, tmp_path, monkeypatch):
    """MuJoCo resets a diverged MjData to the model's defaults and logs to MUJOCO_LOG.TXT in the working
    directory; the native stepper reports the env as non-finite instead: that env's episode ends
    (``nonfinite``, done, no reward) on its last finite state, the others step on, nothing is written."""
    monkeypatch.chdir(tmp_path)
    cfg, parts = flat
    env = native_env(cfg, parts, native_threads=2)
    reset = jax.vmap(lambda k, f: env.reset_at(k, f, noise_scale=0.0, hardware_scale=0.0, push_scale=0.0))
    state = reset(jax.random.split(jax.random.PRNGKey(0), 3), jnp.array([10, 120, 300]))
    blown = state.pipeline_state.replace(qvel=state.pipeline_state.qvel.at[1].set(1e30))  # past mjMAXVAL
    after = jax.device_get(jax.vmap(env.step)(state.replace(pipeline_state=blown), jnp.zeros((3, env.action_size))))
    np.testing.assert_array_equal(after.metrics["nonfinite"], [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(after.done, [0.0, 1.0, 0.0])
    assert after.reward[1] == 0.0 and np.all(after.reward[[0, 2]] > 0)
    before = np.asarray(state.pipeline_state.qpos)
    np.testing.assert_array_equal(after.pipeline_state.qpos[1], before[1])
    moved = np.abs(after.pipeline_state.qpos[[0, 2]] - before[[0, 2]]).max()
    assert np.all(np.isfinite(after.pipeline_state.qpos)) and moved > 1e-4
    assert not list(tmp_path.iterdir())


def test_thread_count_does_not_change_the_result(flat):
    cfg, parts = flat
    frames = jnp.arange(0, 400, 50)
    out = []
    for threads in (1, 2):
        env = native_env(cfg, parts, native_threads=threads)
        state = jax.vmap(lambda k, f: env.reset_at(k, f))(jax.random.split(jax.random.PRNGKey(3), 8), frames)
        out.append(jax.device_get(jax.vmap(env.step)(state, jnp.full((8, env.action_size), 0.3)).pipeline_state))
    for a, b in zip(jax.tree_util.tree_leaves(out[0]), jax.tree_util.tree_leaves(out[1]), strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_hardware_variant_scales_gains_and_friction_as_a_rebuilt_model_would(flat):
    """Kp and Kd scaled per env and a per-env sliding friction, against plain MuJoCo on a model whose
    actuators and friction were rewritten to those values (an independent way to the same robot).
    Both on the explicit Euler integrator: implicitfast would damp the rebuilt actuators implicitly
    and the scaling's extra joint torque explicitly."""
    cfg, parts = flat
    model = with_solver_options(parts.model, cfg.env)
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    gains = g1.gains(model)
    names = g1.actuated_joint_names(model)
    qadr, vadr = np.array(g1.joint_qpos_indices(model, names)), np.array(g1.joint_dof_indices(model, names))
    sim = NativeSim(model, Actuation(g1.DECIMATION, qadr, vadr, gains.damping, gains=True), threads=2)
    rng = np.random.default_rng(0)
    kp, kd = rng.uniform(0.8, 1.2, (2, model.nu)), rng.uniform(0.8, 1.2, (2, model.nu))
    friction = np.array([0.4, 1.5])
    qpos = qpos_from_motion(parts.motion, model)[[50, 250]]
    target = qpos[:, qadr] + rng.uniform(-0.2, 0.2, (2, model.nu))
    fresh = sim.make_data()
    data = jax.vmap(lambda q: sim.forward(fresh.replace(qpos=q)))(jnp.asarray(qpos, jnp.float32))
    for _ in range(3):
        data = sim.step(data, jnp.asarray(target, jnp.float32), jnp.asarray(kp), jnp.asarray(kd), jnp.asarray(friction))
    for i in range(2):
        rebuilt = copy.deepcopy(model)
        rebuilt.actuator_gainprm[:, 0] = kp[i] * gains.stiffness
        rebuilt.actuator_biasprm[:, 1] = -kp[i] * gains.stiffness
        rebuilt.actuator_biasprm[:, 2] = -kd[i] * gains.damping
        rebuilt.geom_friction[:, 0] = friction[i]
        rebuilt.pair_friction[:, 0:2] = friction[i]
        d = mujoco.MjData(rebuilt)
        d.qpos[:] = np.asarray(jnp.asarray(qpos[i], jnp.float32))
        d.ctrl[:] = target[i]
        for _ in range(3 * g1.DECIMATION):
            mujoco.mj_step(rebuilt, d)
        np.testing.assert_allclose(np.asarray(data.qpos[i]), d.qpos, atol=2e-5)
        np.testing.assert_allclose(np.asarray(data.qvel[i]), d.qvel, atol=5e-3)


def test_settings_native_physics_cannot_honour_name_their_field(capsys):
    with pytest.raises(PhysicsError, match=r"expected a thread count >= 1, got 0 \(default: the \d+ cores") as err:
        check_physics(replace(EnvConfig(), physics="native", native_threads=0))
    assert err.value.field == "env.native_threads"
    with pytest.raises(PhysicsError, match="sizes Warp's buffers; physics = 'native' cannot honour it") as err:
        check_physics(replace(EnvConfig(), physics="native", warp_contacts_per_env=64))
    assert err.value.field == "env.warp_contacts_per_env"
    check_physics(replace(EnvConfig(), physics="native", native_threads=4096))
    assert "env.native_threads = 4096 is more than the" in capsys.readouterr().err
    check_physics(replace(EnvConfig(), physics="native", hardware=HardwareConfig(enabled=True)))  # it runs it


# ---------------------------------------------------------------------- the same physics as MJX


@pytest.fixture(scope="module", params=[DEMO], ids=["demo"])
def both_rollouts(request):
    """The same starts (reference states of frames spread over the clip) and the same open-loop
    actions (each step commands the reference's joint pose of the frame it is rewarded against) for
    1 s, on the native and the MJX-JAX implementation; one compiled rollout each. The demo's starts
    stand on the floor and on its boxes, so it covers the flat clip's contacts too (the flat clip's
    own parametrisation was dropped: its MJX compile cost the suite ~140 s)."""
    cfg = load_run_config(request.param)
    parts = build_parts(cfg.task)
    frames = np.linspace(0, parts.motion.num_frames - CONTROL_STEPS - 2, NUM_ENVS).astype(int)
    out = {}
    for physics in ("native", "jax"):
        env = TrackingEnv(
            parts.model, parts.motion, parts.heightmap, parts.valid_start, replace(cfg.env, physics=physics)
        )
        index = frames[None, :] + 1 + np.arange(CONTROL_STEPS)[:, None]
        actions = (np.asarray(env.ref.joint_pos)[index] - np.asarray(env.default_joint_pos)) / np.asarray(
            env.action_scale
        )

        def rollout(keys, starts, actions, env=env):
            state = jax.vmap(lambda k, f: env.reset_at(k, f, noise_scale=0.0))(keys, starts)

            def body(s, a):
                s = jax.vmap(env.step)(s, a)
                return s, (s.pipeline_state.xpos[:, env.body_ids], s.obs, s.reward, s.metrics)

            return state.obs, jax.lax.scan(body, state, actions)[1]

        keys = jax.random.split(jax.random.PRNGKey(0), NUM_ENVS)
        run = jax.jit(rollout)(keys, jnp.asarray(frames), jnp.asarray(actions, jnp.float32))
        out[physics] = jax.device_get(run)
    return request.param.stem, out


def test_native_and_mjx_agree_on_the_first_step_to_float32_tolerance(both_rollouts):
    _, out = both_rollouts
    (reset_n, (_, obs_n, reward_n, metrics_n)), (reset_j, (_, obs_j, reward_j, metrics_j)) = out["native"], out["jax"]
    np.testing.assert_allclose(reset_n["state"], reset_j["state"], atol=1e-5)
    np.testing.assert_allclose(obs_n["state"][0], obs_j["state"][0], atol=1e-4)
    np.testing.assert_allclose(reward_n[0], reward_j[0], atol=1e-5)
    for name in ("body_pos_error_m", "reward/body_pos", "reward/anchor_ori", "reward/joint_limit"):
        np.testing.assert_allclose(metrics_n[name][0], metrics_j[name][0], atol=1e-5)


def test_native_and_mjx_bodies_agree_after_one_second(both_rollouts):
    """Measured on this 2-core CPU: 2.2 mm on the flat clip, 2.1 mm on the demo boxes after 1 s, 1e-4 mm
    after one step (docs/physics.md says what makes them drift apart: an actuator whose force is clamped)."""
    name, out = both_rollouts
    err_m = np.linalg.norm(out["native"][1][0] - out["jax"][1][0], axis=-1)  # (steps, envs, bodies)
    assert err_m[-1].mean() <= 5e-3, f"{name}: {1e3 * err_m[-1].mean():.1f} mm after 1 s"
    assert err_m[0].mean() <= 2e-4  # one control step: float32 against float64
