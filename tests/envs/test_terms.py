"""A term declared once appears everywhere: a test-only observation and reward term, registered here
and named in a test-only config, show up in the reward sum, the metrics, the observation layout and
vectors, the exported ONNX metadata and the plain-MuJoCo observer of sim2sim, with no other edit."""

from __future__ import annotations

from dataclasses import dataclass, replace

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from egohtr_rl.envs import terms as T
from egohtr_rl.envs.config import EnvConfig, RewardConfig
from egohtr_rl.envs.native import get_data_into
from egohtr_rl.envs.setup import build_parts
from egohtr_rl.envs.tracking import TrackingEnv
from egohtr_rl.robot import g1
from egohtr_rl.tasks import load_task
from tests.conftest import REPO

pytestmark = pytest.mark.slow(suite_s=15)  # each of its tests

if "test_pelvis_height_m" not in T.OBSERVATIONS:

    @T.observation("test_pelvis_height_m")
    def _pelvis_height(o: T.ObsInputs):
        return o.qpos[2:3]

    @T.reward("test_upright")
    def _upright(r: T.RewardInputs, c):
        return jnp.exp(-jnp.sum((r.body_pos_w[r.anchor] - r.ref_pos_w[r.anchor])[2:] ** 2) / c.test_upright_sigma_m**2)


@dataclass(frozen=True)
class TestRewards(RewardConfig):
    test_upright: float = 0.7
    test_upright_sigma_m: float = 0.2


CFG = EnvConfig(
    observations=(*EnvConfig().observations[:3], "test_pelvis_height_m", *EnvConfig().observations[3:]),
    rewards=TestRewards(terms=(*RewardConfig().terms, "test_upright")),
    physics="native",  # the terms' plumbing is under test, not MJX (tests/envs/test_native.py compares the two)
)


@pytest.fixture(scope="module")
def parts():
    return build_parts(load_task(REPO / "tasks" / "flat_cmu_01_01.toml"))


@pytest.fixture(scope="module")
def env(parts):
    return TrackingEnv(parts.model, parts.motion, parts.heightmap, parts.valid_start, CFG)


@pytest.fixture(scope="module")
def stepped(env):
    s0 = jax.jit(env.reset_at)(jax.random.PRNGKey(0), 30, 0.0)
    return s0, jax.jit(env.step)(s0, 0.1 * jnp.ones(env.action_size))


def test_the_added_terms_are_in_the_layout_and_vectors(env, stepped):
    layout = env.observation_names()
    names = [n for n, _ in layout]
    assert names[3] == "test_pelvis_height_m" and dict(layout)["test_pelvis_height_m"] == 1
    assert sum(s for _, s in layout) == env.observation_size["state"][0]
    _, s = stepped
    offset = sum(size for _, size in layout[:3])
    assert float(s.obs["state"][offset]) == pytest.approx(float(s.pipeline_state.qpos[2]))
    # the critic has it too, at the same place (its first terms are the actor's, noise-free)
    assert float(s.obs["privileged_state"][offset]) == pytest.approx(float(s.pipeline_state.qpos[2]))


def test_the_added_reward_is_summed_and_logged(env, stepped):
    _, s = stepped
    assert "reward/test_upright" in env.metric_names() and "reward/test_upright" in s.metrics
    frame = int(s.info["frame"])
    anchor_z = float(s.pipeline_state.xpos[env.mj_model.body(g1.ANCHOR_BODY).id, 2])
    ref_z = float(env.ref.body_pos_w[frame, env.anchor, 2])
    expected = np.exp(-((anchor_z - ref_z) ** 2) / 0.2**2)  # the anchor's height error alone
    assert float(s.metrics["reward/test_upright"]) == pytest.approx(expected, rel=1e-4)
    weights = {name: getattr(CFG.rewards, name) for name in CFG.rewards.terms}
    total = (
        sum(weights[k.split("/", 1)[1]] * float(v) for k, v in s.metrics.items() if k.startswith("reward/")) * env.dt_s
    )
    assert float(s.reward) == pytest.approx(total, rel=1e-5)


def test_a_zero_weight_drops_a_term_and_unknown_names_are_refused(parts):
    pi0 = TrackingEnv(
        parts.model, parts.motion, parts.heightmap, parts.valid_start, EnvConfig(rewards=RewardConfig(contact=0.0))
    )
    assert "reward/contact" not in pi0.metric_names() and "reward/body_pos" in pi0.metric_names()
    with pytest.raises(T.TermError, match="env.observations: unknown term 'no_such_term'"):
        T.check_terms(replace(EnvConfig(), observations=("no_such_term",)))
    with pytest.raises(T.TermError, match="has no weight"):
        T.check_terms(replace(EnvConfig(), rewards=RewardConfig(terms=("test_upright",))))


def test_onnx_metadata_and_the_sim2sim_observer_follow(env, stepped, tmp_path):
    """Export metadata of this env lists the term; the observer rebuilds the actor vector from MjData."""
    from egohtr_rl.export.export_run import metadata
    from egohtr_rl.export.sim2sim import Observer, OnnxPolicy
    from egohtr_rl.scene.heightmap import Heightmap
    from egohtr_rl.scene.scan import ScanPattern
    from egohtr_rl.train.config import RunConfig

    cfg = RunConfig(task=load_task(REPO / "tasks" / "flat_cmu_01_01.toml"), env=CFG)
    meta = metadata(cfg, env)
    assert "test_pelvis_height_m:1" in meta["observation_names"].split(",")
    reference = {
        "joint_pos": np.asarray(env.ref.joint_pos),
        "joint_vel": np.asarray(env.ref.joint_vel),
        "body_pos_w": np.asarray(env.ref.body_pos_w),
        "body_quat_w": np.asarray(env.ref.body_quat_w),
    }
    policy = OnnxPolicy(None, meta, reference, tmp_path / "policy.onnx")
    heightmap = Heightmap(np.asarray(env.heights, np.float64), np.asarray(env.hm_origin, np.float64), env.hm_res)
    observer = Observer(env.mj_model, policy, heightmap, ScanPattern(CFG.scan_size_m, CFG.scan_spacing_m))
    _, s = stepped
    data = mujoco.MjData(env.mj_model)
    get_data_into(data, s.pipeline_state)  # body poses as the step left them (as mj_step does)
    ours = observer(data, int(s.info["frame"]), np.asarray(s.info["last_action"]))
    np.testing.assert_allclose(ours, np.asarray(s.obs["state"]), atol=2e-4)
