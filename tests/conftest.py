"""Shared fixtures: shipped demo paths and small constructed inputs."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

from egohtr_rl.cache import enable_jax_compilation_cache
from tests.ray_cluster import LocalRayCluster

# MJX compiles slowly on CPU: keep compiled programs across runs, outside the repository.
enable_jax_compilation_cache()
# ... and compile them without LLVM's optimisation passes (XLA reads the flag when its CPU client starts;
# the CLI runs the tests start inherit it). The programs the tests run are small and short, so the slower
# code costs less than the compile time it saves, and the cache keys of these programs differ from those
# of optimised ones: a user's training never loads them. Native-physics programs (a host callback) are
# never cached, so every training process of the suite compiles them again.
os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_backend_optimization_level=0".strip()

REPO = Path(__file__).resolve().parent.parent
DEMO = REPO / "assets" / "demo"
SHARED_BVH = REPO.parent / "shared" / "data" / "cmu_01_01.bvh"


def cli(*args: str) -> list[str]:
    """``egohtr-rl ARGS`` as a subprocess command, run by this interpreter."""
    return [sys.executable, "-m", "egohtr_rl.cli", *args]


@pytest.fixture(scope="session")
def demo_human_path() -> Path:
    return DEMO / "climb_box_up_human.npy"


@pytest.fixture(scope="session")
def demo_boxes_path() -> Path:
    return DEMO / "climb_boxes.obj"


def write_bvh(path: Path, hierarchy: str, frames: np.ndarray, frame_time: float = 1 / 30) -> Path:
    lines = ["HIERARCHY", hierarchy.strip(), "MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time:.7f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in frames]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def ray_cluster():
    """A real Ray cluster on loopback for the queue tests: a head with no CPU (it schedules, never trains)
    and two 1-CPU workers; one per test module, stopped also on failure."""
    with LocalRayCluster(head_cpus=0, workers=(1, 1)) as cluster:
        yield cluster


def suite_seconds(item) -> float:
    """A slow test's ``@pytest.mark.slow(suite_s=S)``: about how long it takes in the whole suite on a
    2-core machine (0 when not given)."""
    marker = item.get_closest_marker("slow")
    return float(marker.kwargs.get("suite_s", 0.0)) if marker else 0.0


def pytest_collection_modifyitems(config, items):
    """Modules holding slow tests run first, the longest (the sum of their tests' ``suite_s``) first, the
    rest in collected order: xdist's workers (``-n``, one module at a time, in this order with
    ``--no-loadscope-reorder``) start the long ones at once instead of one of them ending the run alone."""
    slow = {item.path for item in items if item.get_closest_marker("slow")}
    module_s: dict = {}
    for item in items:
        module_s[item.path] = module_s.get(item.path, 0.0) + suite_seconds(item)
    items.sort(key=lambda item: (item.path not in slow, -module_s[item.path]))


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: one worker more than the cores this process may use (at most ``--maxprocesses``).
    Much of a worker's time is spent waiting on what it started (a CLI training, a Ray cluster, the
    browser), so a spare worker keeps the cores busy."""
    return len(os.sched_getaffinity(0)) + 1
