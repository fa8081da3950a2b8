"""Shared by the viewer tests: a policy file to roll out."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import REPO


@pytest.fixture(scope="session")
def zero_policy(tmp_path_factory):
    """A policy file for the flat task whose actions are all zero (the default pose held by PD)."""
    from egohtr_rl.envs.setup import make_env
    from egohtr_rl.export.export_run import metadata
    from egohtr_rl.export.onnx_policy import REFERENCE_OUTPUTS, PolicyWeights, build_model
    from egohtr_rl.train.config import load_run_config

    cfg = load_run_config(REPO / "tasks" / "flat_cmu_01_01.toml")
    env = make_env(cfg.task, cfg.env)
    n = env.observation_size["state"][0]
    w = PolicyWeights(
        np.zeros(n, np.float32), np.ones(n, np.float32), (np.zeros((n, 29), np.float32),), (np.zeros(29, np.float32),)
    )
    reference = {k: np.asarray(getattr(env.ref, k)) for k in REFERENCE_OUTPUTS}
    path = tmp_path_factory.mktemp("policy") / "policy.onnx"
    path.write_bytes(build_model(w, reference, metadata(cfg, env)).SerializeToString())
    return path
