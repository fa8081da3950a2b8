"""The PPO learner on a problem with a known answer, and its state surviving a checkpoint round trip.

A batched one-step bandit: every action ends the episode with reward -|a - target|^2, so the optimal
deterministic policy outputs ``target``. No MJX, so it compiles in seconds.
"""

from __future__ import annotations

import pickle

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import State

from egohtr_rl.train.config import PPOConfig
from egohtr_rl.train.learner import Learner, adam_step_counts

TARGET = jnp.array([0.6, -0.4, 0.2])
PPO = PPOConfig(
    num_envs=64,
    num_minibatches=4,
    unroll_length=4,
    num_updates_per_batch=4,
    learning_rate=3e-3,
    entropy_cost=1e-2,
    discounting=0.0,
    policy_hidden=(16,),
    value_hidden=(16,),
    init_noise_std=0.5,
)
EPOCHS = 3


class Bandit:
    """brax's batched-env interface over ``num_envs`` independent one-step episodes."""

    action_size = 3

    def reset(self, keys: jax.Array) -> State:
        n = keys.shape[0]
        obs = {"state": jnp.ones((n, 2)), "privileged_state": jnp.ones((n, 2))}
        zeros = jnp.zeros(n)
        info = {"truncation": zeros, "episode_done": zeros, "episode_metrics": {"sum_reward": zeros, "length": zeros}}
        return State(pipeline_state=None, obs=obs, reward=zeros, done=zeros, metrics={}, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        reward = -jnp.sum((action - TARGET) ** 2, axis=-1)
        ones = jnp.ones_like(reward)
        info = {**state.info, "episode_done": ones, "episode_metrics": {"sum_reward": reward, "length": ones}}
        return state.replace(reward=reward, done=ones, info=info)


@pytest.fixture(scope="module")
def learner() -> Learner:
    return Learner(Bandit(), PPO, steps_per_epoch=20)


def greedy_action(learner: Learner, state) -> np.ndarray:
    policy = learner.make_policy(learner.inference_params(state), deterministic=True)
    action, _ = policy({"state": jnp.ones((1, 2)), "privileged_state": jnp.ones((1, 2))}, jax.random.PRNGKey(0))
    return np.asarray(action[0])


def test_learner_finds_the_known_optimum(learner):
    state = learner.init(seed=0)
    env_state = learner.reset(jax.random.split(jax.random.PRNGKey(1), PPO.num_envs))
    start_error = np.linalg.norm(greedy_action(learner, state) - np.asarray(TARGET))
    for _ in range(EPOCHS):
        state, env_state, metrics = learner.epoch(state, env_state)
    error = np.linalg.norm(greedy_action(learner, state) - np.asarray(TARGET))
    assert start_error > 0.3 and error < 0.1 * start_error, (start_error, error)
    updates = EPOCHS * 20 * PPO.num_updates_per_batch * PPO.num_minibatches
    assert adam_step_counts(state.optimizer_state) == [updates, updates]
    episodes = jax.device_get(metrics["episodes"])  # every step of every env ends an episode
    assert float(episodes["episodes"]) == 20 * PPO.num_envs * PPO.unroll_length == float(episodes["length"])
    assert np.isfinite(float(metrics["loss"]["total_loss"]))


def test_a_pickled_state_continues_identically(learner):
    state = learner.init(seed=3)
    env_state = learner.reset(jax.random.split(jax.random.PRNGKey(4), PPO.num_envs))
    state, env_state, _ = learner.epoch(state, env_state)
    restored = jax.device_put(pickle.loads(pickle.dumps(jax.device_get(state))))
    env_a = learner.reset(jax.random.split(jax.random.PRNGKey(5), PPO.num_envs))
    env_b = learner.reset(jax.random.split(jax.random.PRNGKey(5), PPO.num_envs))
    a, _, _ = learner.epoch(state, env_a)
    b, _, _ = learner.epoch(restored, env_b)  # the same compiled function: no weak types crept in
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert learner.iterate._cache_size() == 1


def test_value_loss_is_rsl_rl_clipped_squared_error(learner):
    """With discount 0 the value target is the reward: v_loss = coef * mean(max((r - V)^2, (r - V_clip)^2)),
    V_clip = V_old + clip(V - V_old, -eps, eps), computed here by hand."""
    from brax.training.types import Transition

    state = learner.init(seed=7)
    b, t = 8, 4
    obs = {
        "state": jax.random.normal(jax.random.PRNGKey(1), (b, t, 2)),
        "privileged_state": jax.random.normal(jax.random.PRNGKey(2), (b, t, 2)),
    }
    normalizer, _, value_params = learner.inference_params(state)
    v = learner.network.value_network.apply(normalizer, value_params, obs)
    reward = jax.random.normal(jax.random.PRNGKey(3), (b, t))
    old_value = v + 1.0  # the rollout's estimate, far enough for the clip to bind
    policy = learner.make_policy(learner.inference_params(state))
    actions, extras = jax.vmap(policy, in_axes=(1, None), out_axes=1)(obs, jax.random.PRNGKey(4))
    data = Transition(
        observation=obs,
        action=actions,
        reward=reward,
        discount=jnp.ones((b, t)),
        next_observation=obs,
        extras={"state_extras": {"truncation": jnp.zeros((b, t))}, "policy_extras": {**extras, "value": old_value}},
    )
    (_, metrics), _ = learner._loss_and_grad(state.params, state.normalizer_params, data, jax.random.PRNGKey(5))
    eps = PPO.clipping_epsilon
    clipped = old_value + jnp.clip(v - old_value, -eps, eps)
    expected = PPO.value_loss_coef * np.mean(np.maximum((reward - v) ** 2, (reward - clipped) ** 2))
    assert float(metrics["v_loss"]) == pytest.approx(float(expected), rel=1e-5)
