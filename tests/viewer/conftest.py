"""Shared by the viewer tests: a policy file to roll out."""

from __future__ import annotations

import pytest

from tests.conftest import REPO
from tests.viewer.policies import zero_policy_file


@pytest.fixture(scope="session")
def zero_policy(tmp_path_factory):
    """A policy file for the flat task whose actions are all zero (the default pose held by PD)."""
    return zero_policy_file(REPO / "tasks" / "flat_cmu_01_01.toml", tmp_path_factory.mktemp("policy") / "policy.onnx")
