"""ONNX export: parity with brax's JAX policy on random parameters for each observation layout,
time-step clamping at both ends, metadata, and a clear error for a run without a checkpoint."""

from __future__ import annotations

import hashlib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import onnx
import onnxruntime as ort
import pytest

from egohtr_rl.envs.config import EnvConfig, HardwareConfig
from egohtr_rl.export.onnx_policy import REFERENCE_OUTPUTS, build_model, numpy_policy, weights_from_brax
from egohtr_rl.train.config import PPOConfig
from egohtr_rl.train.learner import make_networks
from tests.conftest import DEMO, REPO

T_FRAMES = 7
PRIV = 40


def actor_size(cfg: EnvConfig) -> int:
    base = 3 + 3 + 29 + 29 + 29 + 58 * cfg.command_frames + 3 + 6
    scan = (int(round(cfg.scan_size_m[0] / cfg.scan_spacing_m)) + 1) * (
        int(round(cfg.scan_size_m[1] / cfg.scan_spacing_m)) + 1
    )
    return base + (scan if cfg.height_scan else 0) + (0 if cfg.hardware.enabled else 3)


def random_reference(rng):
    return {
        name: rng.normal(
            size=(T_FRAMES, 29) if name.startswith("joint") else (T_FRAMES, 14, 4 if "quat" in name else 3)
        ).astype(np.float32)
        for name in REFERENCE_OUTPUTS
    }


LAYOUTS = {
    "height_scan": EnvConfig(),
    "no_height_scan": EnvConfig(height_scan=False),
    "hardware": EnvConfig(hardware=HardwareConfig(enabled=True)),
}


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_parity_with_the_jax_policy_on_random_parameters(layout):
    from brax.training.acme import running_statistics
    from brax.training.agents.ppo import networks as ppo_networks

    env_cfg = LAYOUTS[layout]
    n = actor_size(env_cfg)
    obs_size = {"state": (n,), "privileged_state": (PRIV,)}
    nets = make_networks(PPOConfig(policy_hidden=(64, 32), value_hidden=(16,)), obs_size, 29)
    key = jax.random.PRNGKey(0)
    rng = np.random.default_rng(1)
    normalizer = running_statistics.init_state(
        {
            "state": jax.ShapeDtypeStruct((n,), jnp.float32),
            "privileged_state": jax.ShapeDtypeStruct((PRIV,), jnp.float32),
        }
    )
    normalizer = normalizer.replace(
        mean={"state": jnp.asarray(rng.normal(size=n), jnp.float32), "privileged_state": jnp.zeros(PRIV)},
        std={"state": jnp.asarray(rng.uniform(0.5, 2.0, size=n), jnp.float32), "privileged_state": jnp.ones(PRIV)},
    )
    params = (normalizer, nets.policy_network.init(key), nets.value_network.init(key))
    policy = ppo_networks.make_inference_fn(nets)(params, deterministic=True)
    obs = rng.normal(size=(200, n)).astype(np.float32)
    jax_actions = np.asarray(policy({"state": jnp.asarray(obs), "privileged_state": jnp.zeros((200, PRIV))}, key)[0])
    weights = weights_from_brax(params)
    np.testing.assert_allclose(numpy_policy(weights, obs), jax_actions, atol=1e-4)
    model = build_model(weights, random_reference(rng), {"observation_names": layout}, dynamic_batch=True)
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    out = session.run(["actions"], {"obs": obs, "time_step": np.zeros((200, 1), np.float32)})[0]
    assert np.abs(out - jax_actions).max() <= 1e-5


def test_time_step_clamping_and_reference_outputs():
    rng = np.random.default_rng(2)
    ref = random_reference(rng)
    from egohtr_rl.export.onnx_policy import PolicyWeights

    w = PolicyWeights(
        np.zeros(5, np.float32), np.ones(5, np.float32), (np.zeros((5, 29), np.float32),), (np.zeros(29, np.float32),)
    )
    model = build_model(w, ref, {"k": "v"})
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    names = [o.name for o in session.get_outputs()]
    assert names == ["actions", *REFERENCE_OUTPUTS]
    for t, expected in ((-5.0, 0), (0.0, 0), (3.0, 3), (T_FRAMES - 1.0, T_FRAMES - 1), (1000.0, T_FRAMES - 1)):
        out = dict(
            zip(
                names,
                session.run(None, {"obs": np.zeros((1, 5), np.float32), "time_step": np.array([[t]], np.float32)}),
            )
        )
        np.testing.assert_array_equal(out["joint_pos"][0], ref["joint_pos"][expected])
        np.testing.assert_array_equal(out["body_quat_w"][0], ref["body_quat_w"][expected])
        assert out["body_pos_w"].shape == (1, 14, 3)
    onnx.checker.check_model(model)
    assert model.opset_import[0].version >= 17
    assert {p.key: p.value for p in model.metadata_props} == {"k": "v"}


def test_export_without_checkpoint_is_a_clear_error(tmp_path):
    from egohtr_rl.cli import main

    (tmp_path / "config.json").write_text("{}")
    assert main(["export", str(tmp_path)]) == 2


def test_metadata_parses_back_to_the_run_config():
    from egohtr_rl.envs.setup import make_env
    from egohtr_rl.export.export_run import metadata
    from egohtr_rl.export.policy_file import parse_metadata
    from egohtr_rl.robot import g1
    from egohtr_rl.train.config import load_run_config
    from tests.test_policy_metadata import export_like_metadata

    cfg = load_run_config(REPO / "tasks" / "climb_box_up.toml")
    env = make_env(cfg.task, cfg.env)
    meta = metadata(cfg, env)
    names = meta["joint_names"].split(",")
    assert names == list(g1.actuated_joint_names()) and meta["joint_names_sdk_order"].split(",") == list(
        g1.SDK_JOINT_ORDER
    )
    gains = g1.gains()
    np.testing.assert_allclose([float(v) for v in meta["joint_stiffness"].split(",")], gains.stiffness, rtol=1e-5)
    np.testing.assert_allclose([float(v) for v in meta["joint_damping"].split(",")], gains.damping, rtol=1e-5)
    np.testing.assert_allclose([float(v) for v in meta["action_scale"].split(",")], gains.action_scale, rtol=1e-5)
    np.testing.assert_allclose(
        [float(v) for v in meta["default_joint_pos"].split(",")], g1.default_joint_pos(), atol=1e-6
    )
    obs = [(n.split(":")[0], int(n.split(":")[1])) for n in meta["observation_names"].split(",")]
    assert obs == env.observation_names() and sum(s for _, s in obs) == env.observation_size["state"][0]
    assert meta["anchor_body_name"] == "torso_link" and float(meta["control_dt"]) == 0.02
    assert meta["task"] == "climb_box_up" and "height_scan" in meta
    assert [float(v) for v in meta["height_scan_size_m"].split(",")] == list(cfg.env.scan_size_m)
    assert float(meta["height_scan_spacing_m"]) == cfg.env.scan_spacing_m
    # play's reader parses back what was written; the metadata tests cover the same fields
    assert set(meta) == set(export_like_metadata())
    parsed = parse_metadata(meta, "policy.onnx")
    assert list(parsed.observations) == env.observation_names() and parsed.motion_frames == env.ref.num_frames
    assert parsed.command_frames == cfg.env.command_frames and parsed.control_dt_s == env.dt_s
    assert parsed.scan.size_m == tuple(cfg.env.scan_size_m) and parsed.scan.num_points == env.scan.num_points
    # named relative to the project, never by a path of the exporting machine; the hashes say which bytes
    assert parsed.task_file == Path("tasks/climb_box_up.toml") and meta["motion"] == "assets/demo/climb_box_up_g1.npz"
    assert meta["task_file_sha256"] == hashlib.sha256((REPO / "tasks" / "climb_box_up.toml").read_bytes()).hexdigest()
    assert meta["motion_sha256"] == hashlib.sha256((DEMO / "climb_box_up_g1.npz").read_bytes()).hexdigest()
    np.testing.assert_allclose(parsed.action_scale, np.asarray(env.action_scale), rtol=1e-5)
