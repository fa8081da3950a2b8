"""Policy files for the viewer's tests, the metadata tests and benchmarks, made without training."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def zero_weights(n_obs: int, n_act: int = 29):
    """A policy whose actions are all zero (the default pose held by PD), for ``n_obs`` observations."""
    from egohtr_rl.export.onnx_policy import PolicyWeights

    return PolicyWeights(
        np.zeros(n_obs, np.float32),
        np.ones(n_obs, np.float32),
        (np.zeros((n_obs, n_act), np.float32),),
        (np.zeros(n_act, np.float32),),
    )


def zero_policy_file(task: Path, path: Path) -> Path:
    """An exported policy for ``task`` whose actions are all zero (the default pose held by PD)."""
    from egohtr_rl.envs.setup import make_env
    from egohtr_rl.export.export_run import metadata
    from egohtr_rl.export.onnx_policy import REFERENCE_OUTPUTS, build_model
    from egohtr_rl.train.config import load_run_config

    cfg = load_run_config(task)
    env = make_env(cfg.task, cfg.env)
    zeros = zero_weights(env.observation_size["state"][0], env.action_size)
    reference = {k: np.asarray(getattr(env.ref, k)) for k in REFERENCE_OUTPUTS}
    path.write_bytes(build_model(zeros, reference, metadata(cfg, env)).SerializeToString())
    return path


def small_policy_bytes(metadata: dict[str, str], n_obs: int, frames: int, bodies: int = 14) -> bytes:
    """A zero-action policy file holding a random clip of ``frames`` frames, with ``metadata`` as given
    (no env built: for checks that run before a rollout)."""
    from egohtr_rl.export.onnx_policy import REFERENCE_OUTPUTS, build_model

    rng = np.random.default_rng(0)
    shapes = {"joint_pos": (29,), "joint_vel": (29,), "body_quat_w": (bodies, 4)}
    reference = {k: rng.normal(size=(frames, *shapes.get(k, (bodies, 3)))) for k in REFERENCE_OUTPUTS}
    return build_model(zero_weights(n_obs), reference, metadata).SerializeToString()
