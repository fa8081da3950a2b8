"""The env's one reader of contacts (``egohtr_rl/envs/physics.py``): the sensor reader, which the
Warp implementation uses, against MJX's JAX internals that the project has trained with, and both
against MuJoCo's own contact forces, on recorded states of the climb."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from egohtr_rl.envs.contacts import penalised_contacts
from egohtr_rl.envs.native import Actuation, NativeSim
from egohtr_rl.envs.physics import InternalsReader, Physics, PhysicsError, SensorReader, contact_capacity
from egohtr_rl.envs.setup import build_parts
from egohtr_rl.export.sim2sim import foot_forces_n
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import qpos_from_motion
from egohtr_rl.train.config import load_run_config
from tests.conftest import REPO, cli

pytestmark = pytest.mark.slow(suite_s=5)  # each of its tests


@pytest.fixture(scope="module")
def recorded():
    """States of the climb in plain MuJoCo: reference poses let fall for a few steps under PD (feet
    loaded, some on the box) and poses sunk 30-45 cm (shins, pelvis and torso in the terrain)."""
    cfg = load_run_config(REPO / "tasks" / "climb_box_up.toml")
    parts = build_parts(cfg.task)
    model = parts.model
    qpos_ref = qpos_from_motion(parts.motion, model)
    data = mujoco.MjData(model)
    states = []
    for frame in range(0, parts.motion.num_frames - 1, 60):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = qpos_ref[frame]
        data.ctrl[:] = g1.default_joint_pos()
        for _ in range(20):
            mujoco.mj_step(model, data)
        states.append((data.qpos.copy(), data.qvel.copy(), data.ctrl.copy()))
    for frame, sink in ((100, 0.3), (300, 0.45), (500, 0.35)):
        q = qpos_ref[frame].copy()
        q[2] -= sink
        states.append((q, np.zeros(model.nv), g1.default_joint_pos()))
    pen = penalised_contacts(model, parts.motion, g1.SUPPORT_GEOMS, cfg.env.rewards.undesired_contacts_ref_margin_m)
    return model, states, pen


@pytest.fixture(scope="module")
def both(recorded):
    """Both readers on MJX's JAX implementation (sensors on), one compiled forward pass for all states."""
    model, states, pen = recorded
    mx = mjx.put_model(model)
    internals = InternalsReader(model, pen.geom_body, len(pen.body_names))
    sensors = SensorReader(model, pen.geom_body, len(pen.body_names))

    def read(qpos, qvel, ctrl):
        d = mjx.forward(mx, mjx.make_data(mx).replace(qpos=qpos, qvel=qvel, ctrl=ctrl))
        return internals.foot_loads_n(d), sensors.foot_loads_n(d), internals.touching(d), sensors.touching(d)

    stacked = [jnp.asarray(np.stack(x), jnp.float32) for x in zip(*states)]
    return [np.asarray(x) for x in jax.jit(jax.vmap(read))(*stacked)]


def test_foot_loads_agree_between_readers_and_with_mujoco(recorded, both):
    model, states, _ = recorded
    loads_internal, loads_sensor, _, _ = both
    data = mujoco.MjData(model)
    feet = tuple(frozenset(model.geom(n).id for n in side) for side in g1.FOOT_GEOMS)
    reference = []
    for qpos, qvel, ctrl in states:
        data.qpos[:], data.qvel[:], data.ctrl[:] = qpos, qvel, ctrl
        mujoco.mj_forward(model, data)
        reference.append(foot_forces_n(model, data, feet))
    reference = np.array(reference)
    assert (reference > 50.0).sum() >= 10  # standing feet carry load in most states
    np.testing.assert_allclose(loads_sensor, loads_internal, rtol=2e-3, atol=0.5)
    # MJX (float32, its own solver) against MuJoCo on the standing states; the sunk ones are deep
    # interpenetrations where neither solver converges to one answer
    standing = slice(0, len(states) - 3)
    np.testing.assert_allclose(loads_internal[standing], reference[standing], rtol=0.15, atol=5.0)


def test_touching_bodies_agree_between_readers(recorded, both):
    _, _, pen = recorded
    _, _, touch_internal, touch_sensor = both
    np.testing.assert_array_equal(touch_sensor, touch_internal)
    sunk = touch_internal[-3:]
    assert sunk.any(axis=1).all() and sunk.sum() >= 4  # the sunk poses touch with several bodies
    assert {"pelvis", "left_knee_link"} & {pen.body_names[i] for i in np.flatnonzero(sunk.any(axis=0))}


def test_native_physics_reads_the_same_loads_and_touches(recorded, both):
    """MuJoCo's C library behind the env (``native``) reads its sensors: the same touching bodies as
    MJX's internals, and foot loads as MJX's (float32, its own solver) on the standing states."""
    model, states, pen = recorded
    names = g1.actuated_joint_names(model)
    actuation = Actuation(
        g1.DECIMATION,
        np.array(g1.joint_qpos_indices(model, names)),
        np.array(g1.joint_dof_indices(model, names)),
        g1.gains(model).damping,
    )
    sim = NativeSim(model, actuation, threads=2)
    sensors = SensorReader(model, pen.geom_body, len(pen.body_names))
    qpos, qvel, ctrl = (jnp.asarray(np.stack(x), jnp.float32) for x in zip(*states))
    data = jax.vmap(lambda q, v, c: sim.forward(sim.make_data().replace(qpos=q, qvel=v, ctrl=c)))(qpos, qvel, ctrl)
    loads, touching = np.asarray(jax.vmap(sensors.foot_loads_n)(data)), np.asarray(jax.vmap(sensors.touching)(data))
    loads_internal, _, touch_internal, _ = both
    np.testing.assert_array_equal(touching, touch_internal)
    standing = slice(0, len(states) - 3)
    assert (loads[standing] > 50.0).sum() >= 10
    np.testing.assert_allclose(loads[standing], loads_internal[standing], rtol=0.15, atol=5.0)


def test_warp_buffers_are_sized_from_the_pairs_and_bad_settings_name_their_field(recorded):
    from dataclasses import replace

    from egohtr_rl.envs.config import EnvConfig, HardwareConfig
    from egohtr_rl.envs.physics import check_physics

    model, _, _ = recorded
    types = [model.geom_type[a if model.geom_bodyid[a] else b] for a, b in zip(model.pair_geom1, model.pair_geom2)]
    most = sum(
        1 if t == mujoco.mjtGeom.mjGEOM_SPHERE else 2 if t == mujoco.mjtGeom.mjGEOM_CAPSULE else 8 for t in types
    )
    assert contact_capacity(model) == int(np.ceil(1.5 * most))
    with pytest.raises(PhysicsError, match="expected 'auto' or one of jax, warp, native, got 'mujoco'") as err:
        Physics("mujoco")
    assert err.value.field == "env.physics"
    with pytest.raises(PhysicsError, match="'warp' does not run the hardware variant"):
        check_physics(replace(EnvConfig(), physics="warp", hardware=HardwareConfig(enabled=True)))
    with pytest.raises(PhysicsError, match="expected 0 .* got -3") as err:
        check_physics(replace(EnvConfig(), warp_contacts_per_env=-3))
    assert err.value.field == "env.warp_contacts_per_env"


@pytest.fixture(scope="module")
def warp_env():
    """The flat clip's env on MJX's Warp implementation (on the CPU: warp-lang runs its kernels there)."""
    pytest.importorskip("warp", reason="the Warp implementation needs warp-lang: pip install -e .[dev,warp]")
    from dataclasses import replace

    from egohtr_rl.envs.setup import make_env

    cfg = load_run_config(REPO / "tasks" / "flat_cmu_01_01.toml")
    return make_env(cfg.task, replace(cfg.env, physics="warp"), num_worlds=2)


def test_the_warp_implementation_steps_as_mujoco_does(warp_env):
    """Two envs reset at reference frames, three control steps on Warp; the same steps in plain
    MuJoCo (float64, same solver caps) land on the same state and the same foot loads."""
    env = warp_env
    frames, steps = np.array([10, 200]), 3
    action = 0.1 * np.ones(env.action_size, np.float32)
    reset = jax.vmap(lambda k, f: env.reset_at(k, f, noise_scale=0.0, hardware_scale=0.0, push_scale=0.0))
    state = jax.jit(reset)(jax.random.split(jax.random.PRNGKey(0), 2), jnp.asarray(frames))
    start = jax.device_get(state.pipeline_state)
    step = jax.jit(jax.vmap(env.step))
    for _ in range(steps):
        state = step(state, jnp.tile(action, (2, 1)))
    loads = np.asarray(jax.vmap(env.contacts.foot_loads_n)(state.pipeline_state))
    assert np.asarray(state.metrics["physics_overflow"]).sum() == 0.0
    model = env.mj_model
    data = mujoco.MjData(model)
    for i in range(2):
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = start.qpos[i], start.qvel[i]
        data.ctrl[:] = np.asarray(env.default_joint_pos + env.action_scale * action)
        for _ in range(steps * env.substeps):
            mujoco.mj_step(model, data)
        np.testing.assert_allclose(np.asarray(state.pipeline_state.qpos[i]), data.qpos, atol=5e-3)
        touch = [data.sensordata[model.sensor_adr[model.sensor(f"{s}_sole_touch").id]] for s in ("left", "right")]
        np.testing.assert_allclose(loads[i], touch, rtol=0.05, atol=5.0)
        assert min(touch) > 50.0  # both feet carry the robot at these frames


def test_a_warp_contact_buffer_too_small_is_reported(warp_env):
    from dataclasses import replace

    from egohtr_rl.envs.setup import make_env

    cfg = load_run_config(REPO / "tasks" / "flat_cmu_01_01.toml")
    env = make_env(cfg.task, replace(cfg.env, physics="warp", warp_contacts_per_env=1), num_worlds=2)
    reset = jax.vmap(lambda k, f: env.reset_at(k, f, noise_scale=0.0, hardware_scale=0.0, push_scale=0.0))
    state = jax.jit(reset)(jax.random.split(jax.random.PRNGKey(0), 2), jnp.array([10, 200]))
    state = jax.jit(jax.vmap(env.step))(state, jnp.zeros((2, env.action_size)))
    assert np.asarray(state.metrics["physics_overflow"]).min() == 1.0  # 2 worlds, 1 contact, 6 sole points


def test_episodes_restart_from_the_pool_on_warp(warp_env):
    """The training wrapper on Warp: ended episodes take fresh states from the pool (Warp's shared
    contact buffers are kept, the per-env state replaced) and the next steps stay sound."""
    from egohtr_rl.envs.wrappers import AdaptiveStartWrapper

    wrapped = AdaptiveStartWrapper(warp_env)
    state = jax.jit(wrapped.begin_iteration)(jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 2)))
    step = jax.jit(wrapped.step)
    ended = 0
    for i in range(30):
        state = step(state, jax.random.uniform(jax.random.PRNGKey(i), (2, warp_env.action_size), minval=-1, maxval=1))
        ended += int(np.asarray(state.done).sum())
    assert ended >= 1 and int(state.info["pool_next"]) == ended  # random actions topple the robot
    assert np.isfinite(np.asarray(state.reward)).all() and np.asarray(state.metrics["physics_overflow"]).sum() == 0
    fresh = np.asarray(state.pipeline_state.qpos[:, 2])
    assert (fresh > 0.5).all()  # every env stands again (pelvis height), restarted or still upright


def test_warp_solver_cap_bits_are_mujoco_warps():
    pytest.importorskip("warp", reason="the Warp implementation needs warp-lang: pip install -e .[dev,warp]")
    from mujoco.mjx.third_party.mujoco_warp import OverflowType

    from egohtr_rl.envs.physics import WARP_SOLVER_CAP_BITS

    assert WARP_SOLVER_CAP_BITS == int(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS)


@pytest.mark.parametrize("contacts_per_env, code", [(0, 0), (1, 2)], ids=["sized-from-the-task", "one-contact"])
def test_a_warp_training_counts_solver_caps_and_stops_on_dropped_contacts(warp_env, tmp_path, contacts_per_env, code):
    """6,144 env steps of the flat clip on Warp (on the CPU): with buffers sized from the task the run
    completes and its metrics count the solver's capped steps (no per-step prints in the log); with one
    contact per env the dropped contacts stop it with exit 2."""
    import subprocess

    run = tmp_path / "run"
    cmd = cli("train", str(REPO / "tasks" / "flat_cmu_01_01.toml"))
    cmd += ["--set", 'env.physics="warp"', "--set", f"env.warp_contacts_per_env={contacts_per_env}"]
    cmd += ["--num-envs", "64", "--steps", "6144", "--set", "ppo.num_evals=2", "--set", "ppo.eval_envs=8"]
    cmd += ["--set", "ppo.policy_hidden=[32, 32]", "--set", "ppo.value_hidden=[32, 32]", "--out", str(run)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=3000)
    assert done.returncode == code, done.stderr[-3000:]
    assert "linesearch iterations limit reached" not in done.stdout + done.stderr
    if code:
        assert "Warp's contact or constraint buffers overflowed" in done.stderr.strip().splitlines()[-1]
        return
    from egohtr_rl.train.metrics_file import read_metrics

    last = read_metrics(run)[-1]
    assert int(last["env_steps"]) == 6144 and 0.0 <= float(last["solver_cap_per_step"]) <= 1.0


TUMBLER_XML = """
<mujoco>
  <option timestep="0.005"/>
  <worldbody>
    <geom type="plane" size="2 2 0.1"/>
    <body name="torso" pos="0 0 0.4">
      <freejoint/>
      <geom type="box" size="0.1 0.08 0.05" mass="2"/>
      <body name="leg" pos="0.1 0 0">
        <joint name="hip" type="hinge" axis="0 1 0" range="-1.5 1.5"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" mass="0.5"/>
      </body>
    </body>
  </worldbody>
  <actuator><position joint="hip" kp="40"/></actuator>
</mujoco>
"""


@pytest.mark.parametrize("impl", ["jax", "warp"])
def test_a_step_reads_only_the_state_fields_that_resets_copy(impl):
    """A restart copies ``STATE_FIELDS`` alone (``Physics.restart``, ``take_state``), so the next step
    must depend on nothing else: a step from those fields over another state's data, its floats NaN
    (but for Warp's ``WARP_STALE_READ``, left finite), equals the step from the whole data, with
    contacts, a joint limit and the solver's warm start engaged. A blown-up step reverted by
    ``revert_nonfinite`` then steps as the state it started from."""
    from egohtr_rl.envs.physics import STATE_FIELDS, WARP_STALE_READ

    if impl == "warp":
        pytest.importorskip("warp", reason="the Warp implementation needs warp-lang: pip install -e .[dev,warp]")
    model = mujoco.MjModel.from_xml_string(TUMBLER_XML)
    physics = Physics(impl=impl, contacts_per_env=16, constraint_rows_per_env=64)
    mx = physics.put_model(model)
    step = jax.jit(lambda d: mjx.step(mx, d))

    def settled(hip_target: float, tilt: float):
        d = physics.make_data(mx, model)
        d = d.replace(qpos=d.qpos.at[4].set(tilt), ctrl=jnp.full_like(d.ctrl, hip_target))
        for _ in range(60):  # falls onto the plane, the leg pushed to its limit
            d = step(d)
        return d

    def nan_floats(tree):
        return jax.tree_util.tree_map(
            lambda x: jnp.full_like(x, jnp.nan) if jnp.issubdtype(x.dtype, jnp.floating) else x, tree
        )

    def expect_same_step(got, want):
        for name in ("qpos", "qvel", "qacc_warmstart", "sensordata", "qfrc_constraint"):
            np.testing.assert_array_equal(np.asarray(getattr(got, name)), np.asarray(getattr(want, name)), name)
        for name in ("xpos", "cvel"):  # the world body's entries never change: Warp does not rewrite them
            np.testing.assert_array_equal(np.asarray(getattr(got, name))[1:], np.asarray(getattr(want, name))[1:], name)

    data, other = settled(1.6, 0.3), settled(-1.0, -0.2)
    assert float(jnp.abs(data.qacc_warmstart).max()) > 0  # the warm start is in play
    garbage = nan_floats(other)
    if impl == "warp":
        finite = {f: getattr(other._impl, f) for f in WARP_STALE_READ}
        garbage = garbage.replace(_impl=garbage._impl.replace(**finite))
    restarted = physics.restart(jnp.asarray(True), data, garbage)
    for name in STATE_FIELDS:
        np.testing.assert_array_equal(np.asarray(getattr(restarted, name)), np.asarray(getattr(data, name)))
    assert np.isnan(np.asarray(restarted.xpos)).all()  # everything else is the garbage
    expect_same_step(step(restarted), step(data))
    np.testing.assert_array_equal(np.asarray(physics.restart(jnp.asarray(False), data, other).qpos), other.qpos)

    blown = physics.revert_nonfinite(jnp.asarray(False), nan_floats(other), data)
    expect_same_step(step(blown), step(data))
    kept = physics.revert_nonfinite(jnp.asarray(True), other, data)
    np.testing.assert_array_equal(np.asarray(kept.qpos), np.asarray(other.qpos))

    taken = physics.take_state(jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), data), 1, other)
    np.testing.assert_array_equal(np.asarray(taken.qvel), np.asarray(data.qvel))
