"""Policy files for the viewer's tests and benchmarks, made without training."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def zero_policy_file(task: Path, path: Path) -> Path:
    """An exported policy for ``task`` whose actions are all zero (the default pose held by PD)."""
    from egohtr_rl.envs.setup import make_env
    from egohtr_rl.export.export_run import metadata
    from egohtr_rl.export.onnx_policy import REFERENCE_OUTPUTS, PolicyWeights, build_model
    from egohtr_rl.train.config import load_run_config

    cfg = load_run_config(task)
    env = make_env(cfg.task, cfg.env)
    n, j = env.observation_size["state"][0], env.action_size
    zeros = PolicyWeights(
        np.zeros(n, np.float32), np.ones(n, np.float32), (np.zeros((n, j), np.float32),), (np.zeros(j, np.float32),)
    )
    reference = {k: np.asarray(getattr(env.ref, k)) for k in REFERENCE_OUTPUTS}
    path.write_bytes(build_model(zeros, reference, metadata(cfg, env)).SerializeToString())
    return path
