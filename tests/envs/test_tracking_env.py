"""The MJX tracking env on the demo task: observations, terminations, non-finite states, contacts."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from egohtr_rl.envs.config import EnvConfig
from egohtr_rl.envs.setup import build_parts, valid_start_frames
from egohtr_rl.envs.tracking import TrackingEnv
from egohtr_rl.tasks import load_task
from tests.conftest import REPO

pytestmark = pytest.mark.slow(suite_s=25)  # each of its tests


@pytest.fixture(scope="module")
def parts():
    return build_parts(load_task(REPO / "tasks" / "climb_box_up.toml"))


@pytest.fixture(scope="module")
def env(parts):
    # MJX itself is under test here (EnvConfig's "auto" would pick MuJoCo's C library on this CPU)
    return TrackingEnv(parts.model, parts.motion, parts.heightmap, parts.valid_start, EnvConfig(physics="jax"))


@pytest.fixture(scope="module")
def fns(env):
    """``reset_at(key, frame, noise_scale=1.0)`` and ``step``, each compiled once for the module: the
    noise scale is always passed, so a call with and one without it share one program."""
    reset_at = jax.jit(env.reset_at)
    return (lambda key, frame, noise_scale=1.0: reset_at(key, frame, noise_scale)), jax.jit(env.step)


@pytest.fixture(scope="module")
def hardware(parts):
    """The hardware variant, and its ``reset_at`` compiled once: every test calls it with all five
    arguments (key, frame, noise, hardware and push scales), so they share one program."""
    from egohtr_rl.envs.config import HardwareConfig

    env = TrackingEnv(
        parts.model,
        parts.motion,
        parts.heightmap,
        parts.valid_start,
        EnvConfig(hardware=HardwareConfig(enabled=True), physics="jax"),
    )
    return env, jax.jit(env.reset_at)


def test_observation_layout(env, fns):
    reset_at, _ = fns
    s = reset_at(jax.random.PRNGKey(0), 10)
    sizes = env.observation_names()
    assert s.obs["state"].shape == (sum(n for _, n in sizes),)
    assert dict(sizes)["height_scan"] == 17 * 11
    assert s.obs["privileged_state"].shape[0] > s.obs["state"].shape[0]
    # standing on the floor at frame 10: the scan sees the pelvis ~0.75 m above the ground ahead
    scan = np.asarray(s.obs["state"])[-3 - 187 : -3]
    assert 0.5 < np.median(scan) < 1.0


def test_tracking_the_reference_does_not_terminate_and_feet_carry_load(env, fns):
    reset_at, step = fns
    s = reset_at(jax.random.PRNGKey(1), 10)
    for _ in range(10):
        s = step(s, jnp.zeros(29))
    assert float(s.info["terminated"]) == 0.0 and float(s.metrics["nonfinite"]) == 0.0
    loads = np.asarray(env._foot_loads(s.pipeline_state))
    assert loads.sum() > 0.3 * env.body_weight_n  # standing: the feet carry the robot


def test_anchor_height_termination(env, fns):
    reset_at, step = fns
    s = reset_at(jax.random.PRNGKey(2), 10)
    d = s.pipeline_state
    s = s.replace(pipeline_state=d.replace(qpos=d.qpos.at[2].add(0.6)))  # lifted far above the reference
    s = step(s, jnp.zeros(29))
    assert float(s.info["terminated"]) == 1.0 and float(s.done) == 1.0


def test_anchor_observation_is_of_the_next_frame(env, fns):
    """Joint command and anchor pose error both refer to the frame the next step is rewarded against."""
    from egohtr_rl.envs import jmath

    reset_at, _ = fns
    s = reset_at(jax.random.PRNGKey(6), 100, 0.0)
    d = s.pipeline_state
    a = env.anchor
    anchor_id = int(env.body_ids[a])
    ref_next = np.asarray(env.ref.body_pos_w[101, a])
    expected = np.asarray(jmath.quat_rotate_inv(d.xquat[anchor_id], jnp.asarray(ref_next) - d.xpos[anchor_id]))
    layout = env.observation_names()
    offset = sum(n for name, n in layout[: [k for k, _ in layout].index("anchor_pos_b")])
    np.testing.assert_allclose(np.asarray(s.obs["state"][offset : offset + 3]), expected, atol=1e-5)
    assert np.linalg.norm(expected) > 1e-3  # the reference moved between frames 100 and 101


def test_reference_touches_exempt_the_kneeling_shins(env):
    """In the demo the human kneels on the box: the reference's shins rest on it, and only then."""
    touch = env.penalised.reference_touch
    names = env.penalised.body_names
    assert set(names) == {"pelvis", "torso_link", "left_knee_link", "right_knee_link"}
    knees = [names.index("left_knee_link"), names.index("right_knee_link")]
    kneeling = np.flatnonzero(touch[:, knees].any(axis=1))
    assert len(kneeling) > 25 and 300 <= kneeling.min() and kneeling.max() <= 520, kneeling
    assert not touch[:300].any()  # walking up to the box: no body but feet and hands near the terrain


def test_non_finite_state_is_caught(env, fns):
    reset_at, step = fns
    s = reset_at(jax.random.PRNGKey(3), 10)
    d = s.pipeline_state
    s = s.replace(pipeline_state=d.replace(qvel=d.qvel.at[0].set(jnp.nan)))
    s2 = step(s, jnp.zeros(29))
    assert float(s2.metrics["nonfinite"]) == 1.0 and float(s2.done) == 1.0 and float(s2.reward) == 0.0
    assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree_util.tree_leaves(s2.obs))


def test_interpenetration_filter(parts):
    from dataclasses import replace

    m = parts.motion
    sunk = m.body_pos_w.copy()
    sunk[5:8] -= [0.0, 0.0, 0.3]  # push three frames 30 cm into the floor
    moved = replace(m, body_pos_w=sunk)
    from egohtr_rl.robot.g1 import TRAIN_CONTACT_GEOMS

    names = [
        parts.model.geom(i).name
        for i in range(parts.model.ngeom)
        if parts.model.geom(i).name.startswith(("floor", "terrain"))
    ]
    valid = valid_start_frames(parts.model, moved, names, TRAIN_CONTACT_GEOMS)
    assert not valid[5:8].any() and valid[:5].all() and not valid[-1]


def test_demo_keeps_only_pairs_the_clip_comes_near(parts):
    """The third demo box stays > 0.59 m from every robot contact geom along the clip: its 12 pairs go."""
    from egohtr_rl.robot.g1 import TRAIN_CONTACT_GEOMS

    pair_names = [parts.model.pair(i).name for i in range(parts.model.npair)]
    assert not [n for n in pair_names if n.endswith("terrain_box_002")]
    assert len(pair_names) == 3 * len(TRAIN_CONTACT_GEOMS)  # floor + the two boxes it climbs


def test_numpy_observer_matches_the_jax_env(env, fns, tmp_path):
    """`egohtr-rl play` rebuilds observations from the ONNX metadata alone: same numbers as the env."""
    from mujoco import mjx

    from egohtr_rl.export.export_run import metadata
    from egohtr_rl.export.onnx_policy import REFERENCE_OUTPUTS, PolicyWeights, build_model
    from egohtr_rl.export.sim2sim import Observer, load_onnx_policy
    from egohtr_rl.train.config import load_run_config

    cfg = load_run_config(REPO / "tasks" / "climb_box_up.toml")
    n = env.observation_size["state"][0]
    w = PolicyWeights(
        np.zeros(n, np.float32), np.ones(n, np.float32), (np.zeros((n, 29), np.float32),), (np.zeros(29, np.float32),)
    )
    reference = {k: np.asarray(getattr(env.ref, k)) for k in REFERENCE_OUTPUTS}
    path = tmp_path / "p.onnx"
    path.write_bytes(build_model(w, reference, metadata(cfg, env)).SerializeToString())
    policy = load_onnx_policy(path)
    reset_at, step = fns
    s = reset_at(jax.random.PRNGKey(5), 40)
    s = step(s, jnp.full(29, 0.1))
    data = mujoco.MjData(env.mj_model)
    mjx.get_data_into(data, env.mj_model, s.pipeline_state)  # body poses as the step left them (as mj_step does)
    from egohtr_rl.scene.scan import ScanPattern

    observer = Observer(
        env.mj_model, policy, parts_heightmap(env), ScanPattern(cfg.env.scan_size_m, cfg.env.scan_spacing_m)
    )
    ours = observer(data, int(s.info["frame"]), np.asarray(s.info["last_action"]))
    np.testing.assert_allclose(ours, np.asarray(s.obs["state"]), atol=2e-4)


def parts_heightmap(env):
    from egohtr_rl.scene.heightmap import Heightmap

    return Heightmap(np.asarray(env.heights, np.float64), np.asarray(env.hm_origin, np.float64), env.hm_res)


def test_evaluation_randomisation_scales(hardware):
    """hardware_scale 0 is the nominal robot with clean observations; push_scale 0 removes only the
    pushes (evaluation); the default keeps the training draw."""
    hw, reset_at = hardware
    key = jax.random.PRNGKey(9)
    train, evaluation, nominal = (hw._draw_randomisation(key, h, p) for h, p in ((1.0, 1.0), (1.0, 0.0), (0.0, 0.0)))
    assert float(jnp.abs(train["push_n"]).min()) > 0 and float(jnp.abs(evaluation["push_n"]).max()) == 0.0
    for name in ("kp", "kd", "mass_kg", "friction", "obs_noise"):
        np.testing.assert_allclose(np.asarray(evaluation[name]), np.asarray(train[name]), rtol=1e-6)
    assert float(train["obs_noise"]) == 1.0 and float(nominal["obs_noise"]) == 0.0
    np.testing.assert_array_equal(np.asarray(nominal["kp"]), 1.0)
    assert float(nominal["mass_kg"]) == 0.0 and float(nominal["friction"]) == 1.0
    # clean observations: two nominal resets with different keys observe the same state
    s1, s2 = (reset_at(jax.random.PRNGKey(k), 10, 0.0, 0.0, 0.0) for k in (1, 2))
    np.testing.assert_array_equal(np.asarray(s1.obs["state"]), np.asarray(s2.obs["state"]))
    assert hw._sim_model(nominal).geom_friction[:, 0].tolist() == np.asarray(hw.mx.geom_friction[:, 0]).tolist()


def test_hardware_variant_randomises_and_hides_base_velocity(env, hardware):
    hw, reset_at = hardware
    names = dict(hw.observation_names())
    assert "base_lin_vel_b" not in names
    s = reset_at(jax.random.PRNGKey(4), 10, 1.0, 1.0, 1.0)  # a training draw
    dr = s.info["dr"]
    assert 0.9 <= float(dr["kp"].min()) and float(dr["kp"].max()) <= 1.1 and float(jnp.abs(dr["kp"] - 1).max()) > 0
    # the gain emulation: Kp' (target - q) == Kp (ctrl' - q) with ctrl' = q + s (target - q)
    d = hw._actuate(s.pipeline_state, jnp.full(29, 0.3), dr)
    q = s.pipeline_state.qpos[hw.qadr]
    np.testing.assert_allclose(np.asarray(d.ctrl - q), np.asarray(dr["kp"] * (0.3 - q)), atol=1e-6)
    # friction: every geom's sliding coefficient is the episode's draw; torsional/rolling unchanged
    assert 0.3 <= float(dr["friction"]) <= 1.6
    mx = hw._sim_model(dr)
    np.testing.assert_allclose(np.asarray(mx.geom_friction[:, 0]), float(dr["friction"]))
    np.testing.assert_array_equal(np.asarray(mx.geom_friction[:, 1:]), np.asarray(hw.mx.geom_friction[:, 1:]))
    assert hw.mx.pair_friction.shape[0] > 0  # the robot-terrain pairs
    np.testing.assert_allclose(np.asarray(mx.pair_friction[:, 0:2]), float(dr["friction"]))
    np.testing.assert_array_equal(np.asarray(mx.pair_friction[:, 2:]), np.asarray(hw.mx.pair_friction[:, 2:]))
    # without the hardware variant every episode steps the one shared model
    assert env._sim_model(env._draw_randomisation(jax.random.PRNGKey(0))) is env.mx
    s2 = jax.jit(hw.step)(s, jnp.zeros(29))
    assert s2.obs["state"].shape == (sum(names.values()),) and float(s2.metrics["nonfinite"]) == 0.0


def test_soft_limits_can_cover_the_reference_pose(parts):
    """With ``rewards.joint_limit_covers_reference`` the soft limits at a frame reach the reference's
    own pose: the demo's kneel holds the left hip roll at its hard limit, outside the 90 % soft range,
    and tracking it exactly then costs no joint-limit penalty (without the option it does)."""
    import dataclasses

    from egohtr_rl.envs import rewards as R
    from egohtr_rl.envs.config import RewardConfig
    from egohtr_rl.robot import g1

    cfg = EnvConfig(physics="jax", rewards=RewardConfig(joint_limit_covers_reference=True))
    covering = TrackingEnv(parts.model, parts.motion, parts.heightmap, parts.valid_start, cfg)
    plain = TrackingEnv(
        parts.model,
        parts.motion,
        parts.heightmap,
        parts.valid_start,
        dataclasses.replace(cfg, rewards=RewardConfig(joint_limit_covers_reference=False)),
    )
    lower, upper = g1.soft_joint_limits(parts.model, parts.motion.joint_names)
    hip = parts.motion.joint_names.index("left_hip_roll_joint")
    frame = 420
    ref = np.asarray(parts.motion.joint_pos[frame])
    assert ref[hip] < lower[hip]  # the reference itself is past the soft limit there
    lo, hi = (np.asarray(a) for a in covering._soft_limits(frame))
    np.testing.assert_allclose(lo, np.minimum(lower, ref), rtol=1e-6)
    np.testing.assert_allclose(hi, np.maximum(upper, ref), rtol=1e-6)
    assert float(R.penalty_joint_limit(jnp.asarray(ref), lo, hi)) == 0.0
    plain_lo, plain_hi = plain._soft_limits(frame)
    expected = np.sum(np.maximum(lower - ref, 0) + np.maximum(ref - upper, 0))
    assert float(R.penalty_joint_limit(jnp.asarray(ref), plain_lo, plain_hi)) == pytest.approx(expected, rel=1e-5)
    beyond = ref.copy()
    beyond[hip] -= 0.01  # past the reference too: only that excess counts
    assert float(R.penalty_joint_limit(jnp.asarray(beyond), lo, hi)) == pytest.approx(0.01, rel=1e-3)
