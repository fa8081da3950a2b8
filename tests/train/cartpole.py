"""A batched cart-pole in pure JAX with brax's env interface: a control task with a known optimum.

Barto, Sutton & Anderson (1983) dynamics with the constants of Gym's ``CartPole-v1``: a 1 kg cart and
a 0.1 kg, 1 m pole (half-length 0.5 m), Euler steps of 0.02 s, the episode fails when the pole leans
past 12 degrees or the cart leaves +-2.4 m. The action is a force of ``FORCE_N * clip(a, -1, 1)``.
Every surviving step earns 1, episodes are capped at ``MAX_STEPS`` (a truncation, bootstrapped by
GAE), so the optimal return is ``MAX_STEPS``; a random policy survives about 20 steps.

Finished episodes restart in place from a fresh random state, and the episode bookkeeping
(``episode_done``, ``episode_metrics``) is what the project's training wrapper writes, so
``Learner`` trains on it unchanged.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import State

GRAVITY_M_S2 = 9.8
CART_MASS_KG = 1.0
POLE_MASS_KG = 0.1
POLE_HALF_LENGTH_M = 0.5
FORCE_N = 10.0
DT_S = 0.02
THETA_LIMIT_RAD = 12 * 2 * jnp.pi / 360
X_LIMIT_M = 2.4
MAX_STEPS = 200


def _fresh(key: jax.Array, n: int) -> jax.Array:
    """(n, 4) states x, x_dot, theta, theta_dot, each uniform in +-0.05 (as Gym)."""
    return jax.random.uniform(key, (n, 4), minval=-0.05, maxval=0.05)


def dynamics(s: jax.Array, force_n: jax.Array) -> jax.Array:
    """One Euler step of the cart-pole for states (n, 4) and forces (n,)."""
    x, x_dot, th, th_dot = s[:, 0], s[:, 1], s[:, 2], s[:, 3]
    total = CART_MASS_KG + POLE_MASS_KG
    pml = POLE_MASS_KG * POLE_HALF_LENGTH_M
    cos, sin = jnp.cos(th), jnp.sin(th)
    temp = (force_n + pml * th_dot**2 * sin) / total
    th_acc = (GRAVITY_M_S2 * sin - cos * temp) / (POLE_HALF_LENGTH_M * (4.0 / 3.0 - POLE_MASS_KG * cos**2 / total))
    x_acc = temp - pml * th_acc * cos / total
    return jnp.stack([x + DT_S * x_dot, x_dot + DT_S * x_acc, th + DT_S * th_dot, th_dot + DT_S * th_acc], axis=1)


class CartPole:
    """``reset(keys)`` and ``step(state, actions)`` over a batch of cart-poles (one key per env)."""

    action_size = 1

    @staticmethod
    def _obs(s: jax.Array) -> dict:
        return {"state": s, "privileged_state": s}

    def reset(self, keys: jax.Array) -> State:
        n = keys.shape[0]
        s = _fresh(keys[0], n)
        zeros = jnp.zeros(n)
        info = {
            "rng": keys[0],
            "steps": zeros,
            "truncation": zeros,
            "episode_done": zeros,
            "episode_metrics": {"sum_reward": zeros, "length": zeros},
        }
        return State(pipeline_state=s, obs=self._obs(s), reward=zeros, done=zeros, metrics={}, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        s = dynamics(state.pipeline_state, FORCE_N * jnp.clip(action[:, 0], -1.0, 1.0))
        failed = (jnp.abs(s[:, 0]) > X_LIMIT_M) | (jnp.abs(s[:, 2]) > THETA_LIMIT_RAD)
        steps = state.info["steps"] + 1
        truncated = (steps >= MAX_STEPS) & ~failed
        done = failed | truncated
        reward = 1.0 - failed.astype(jnp.float32)
        prev_done = state.info["episode_done"]
        em = {k: v * (1 - prev_done) for k, v in state.info["episode_metrics"].items()}
        em = {"sum_reward": em["sum_reward"] + reward, "length": em["length"] + 1}
        rng, key = jax.random.split(state.info["rng"])
        s = jnp.where(done[:, None], _fresh(key, s.shape[0]), s)
        info = {
            "rng": rng,
            "steps": jnp.where(done, 0.0, steps),
            "truncation": truncated.astype(jnp.float32),
            "episode_done": done.astype(jnp.float32),
            "episode_metrics": em,
        }
        return State(
            pipeline_state=s, obs=self._obs(s), reward=reward, done=done.astype(jnp.float32), metrics={}, info=info
        )


def greedy_episode_length(make_policy, params, num_envs: int = 64, seed: int = 0) -> float:
    """Mean length of ``num_envs`` episodes of the deterministic policy, each run to failure or the cap."""
    policy = make_policy(params, deterministic=True)
    s = _fresh(jax.random.PRNGKey(seed), num_envs)

    def body(carry, _):
        s, alive, length = carry
        action, _ = policy({"state": s, "privileged_state": s}, jax.random.PRNGKey(0))
        s = dynamics(s, FORCE_N * jnp.clip(action[:, 0], -1.0, 1.0))
        failed = (jnp.abs(s[:, 0]) > X_LIMIT_M) | (jnp.abs(s[:, 2]) > THETA_LIMIT_RAD)
        alive = alive & ~failed
        return (s, alive, length + alive), None

    carry = (s, jnp.ones(num_envs, bool), jnp.zeros(num_envs))
    (_, _, length), _ = jax.lax.scan(body, carry, None, length=MAX_STEPS)
    return float(jnp.mean(length))
