"""PPO on one device from brax's parts, with the whole learner state in the open.

brax's ``ppo.train`` builds its optimiser internally and hands callbacks only the network parameters,
so a killed run could not continue Adam's moments or the adapted learning rate. This learner is made
of the same pieces -- brax's PPO networks and ``compute_ppo_loss``, ``acting.generate_unroll``, the
running observation statistics and ``adaptive_kl_learning_rate`` -- and keeps everything an update
depends on in :class:`LearnerState`, which a checkpoint saves and restores whole.

One iteration: the env's ``begin_iteration`` hook (adaptive starts, reset pool) if it has one,
``unroll_length`` steps of every env, then ``num_updates_per_batch`` passes of ``num_minibatches``
minibatch updates, then the normaliser update (after SGD, so the KL of the adaptive learning rate
compares like with like, as brax does). ``epoch`` runs ``steps_per_epoch`` iterations.
"""

from __future__ import annotations

import functools
from typing import Any

import flax
import jax
import jax.numpy as jnp
import numpy as np
import optax
from brax.training import acting
from brax.training.acme import running_statistics
from brax.training.agents.ppo import losses as ppo_losses
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import optimizer as ppo_optimizer
from flax import linen

from egohtr_rl.train.config import PPOConfig

EXTRA_FIELDS = ("truncation", "episode_metrics", "episode_done")


@flax.struct.dataclass
class LearnerState:
    """Everything a PPO update reads: restoring it continues training where it stopped."""

    optimizer_state: Any  # optax: clip_by_global_norm, then Adam with an injected (adapted) learning rate
    params: ppo_losses.PPONetworkParams
    normalizer_params: running_statistics.RunningStatisticsState
    key: jax.Array


def strip_weak_types(tree):
    """Concrete dtypes on every leaf, so the donated epoch function is compiled once."""

    def f(leaf):
        leaf = jnp.asarray(leaf)
        return jnp.astype(leaf, leaf.dtype)

    return jax.tree_util.tree_map(f, tree)


def adam_step_counts(optimizer_state) -> list[int]:
    """Update counts held in the optimiser state (one per optax stage that counts)."""
    found = optax.tree_utils.tree_get_all_with_path(optimizer_state, "count")
    return [int(np.asarray(v)) for _, v in found]


def episode_sums(extras: dict) -> dict:
    """Sums over the episodes that ended in a batch: count, length, return and each metric."""
    done = extras["episode_done"]
    out = {"episodes": jnp.sum(done)}
    for name, value in extras["episode_metrics"].items():
        out[name] = jnp.sum(value * done)
    return out


def episode_means(sums: dict) -> dict:
    """``episode/length``, ``episode/sum_reward`` per episode; every other term per env step."""
    n = float(sums["episodes"])
    if n == 0:
        return {}
    length = float(sums["length"])
    out = {"episode/length": length / n, "episode/sum_reward": float(sums["sum_reward"]) / n}
    for name, value in sums.items():
        if name not in ("episodes", "length", "sum_reward"):
            out[f"episode/{name}"] = float(value) / max(length, 1.0)
    return out


def network_factory(ppo: PPOConfig):
    """brax's PPO networks: ELU MLPs, the policy on ``state``, the value on ``privileged_state``."""
    return functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=ppo.policy_hidden,
        value_hidden_layer_sizes=ppo.value_hidden,
        activation=linen.elu,
        policy_obs_key="state",
        value_obs_key="privileged_state",
        init_noise_std=ppo.init_noise_std,
        distribution_type="normal",
    )


def make_networks(ppo: PPOConfig, obs_size, action_size: int) -> ppo_networks.PPONetworks:
    """The run's networks for these observation sizes, observations normalised by running statistics."""
    return network_factory(ppo)(obs_size, action_size, preprocess_observations_fn=running_statistics.normalize)


class Learner:
    """Jitted PPO for a batched brax env (``reset(keys)``, ``step(state, actions)`` over all envs)."""

    def __init__(self, env, ppo: PPOConfig, steps_per_epoch: int):
        self.env = env
        self.cfg = ppo
        self.steps_per_epoch = steps_per_epoch
        self.env_steps_per_epoch = steps_per_epoch * ppo.env_steps_per_iteration
        self.reset = jax.jit(env.reset)
        # the shapes from the jitted reset's own trace, which its first call reuses (one trace, not two)
        obs = jax.eval_shape(self.reset, jax.random.split(jax.random.PRNGKey(0), ppo.num_envs)).obs
        self.obs_size = jax.tree_util.tree_map(lambda x: x.shape[-1:], obs)
        self.network = make_networks(ppo, self.obs_size, env.action_size)
        self.make_policy = ppo_networks.make_inference_fn(self.network)
        # rollouts also record the value estimate when the value loss is clipped around it
        self._rollout_policy = ppo_networks.make_inference_fn(self.network, compute_value=ppo.clip_value_loss)
        self.optimizer = optax.chain(
            optax.clip_by_global_norm(ppo.max_grad_norm),
            optax.inject_hyperparams(optax.adam)(learning_rate=ppo.learning_rate),
        )
        loss = functools.partial(
            ppo_losses.compute_ppo_loss,
            ppo_network=self.network,
            entropy_cost=ppo.entropy_cost,
            discounting=ppo.discounting,
            gae_lambda=ppo.gae_lambda,
            clipping_epsilon=ppo.clipping_epsilon,
            normalize_advantage=True,
            vf_coefficient=2.0 * ppo.value_loss_coef,  # brax halves the squared error
            clipping_epsilon_value=ppo.clipping_epsilon if ppo.clip_value_loss else None,
        )
        self._loss_and_grad = jax.value_and_grad(loss, has_aux=True)
        self.iterate = jax.jit(self._one_iteration, donate_argnums=(0, 1))

    def init(self, seed: int) -> LearnerState:
        key_policy, key_value, key = jax.random.split(jax.random.PRNGKey(seed), 3)
        params = ppo_losses.PPONetworkParams(
            policy=self.network.policy_network.init(key_policy), value=self.network.value_network.init(key_value)
        )
        obs_spec = jax.tree_util.tree_map(
            lambda s: jax.ShapeDtypeStruct(s, jnp.float32), self.obs_size, is_leaf=lambda x: isinstance(x, tuple)
        )
        state = LearnerState(
            optimizer_state=self.optimizer.init(params),
            params=params,
            normalizer_params=running_statistics.init_state(obs_spec),
            key=key,
        )
        return strip_weak_types(state)

    @staticmethod
    def inference_params(state: LearnerState) -> tuple:
        """(normaliser, policy, value): what ``make_policy``, the exporter and the evaluator take."""
        return state.normalizer_params, state.params.policy, state.params.value

    def _minibatch(self, carry, data, normalizer_params):
        optimizer_state, params, key = carry
        key, key_loss = jax.random.split(key)
        (_, metrics), grads = self._loss_and_grad(params, normalizer_params, data, key_loss)
        optimizer_state, lr = ppo_optimizer.adaptive_kl_learning_rate(
            optimizer_state, metrics["kl_mean"], self.cfg.desired_kl
        )
        updates, optimizer_state = self.optimizer.update(grads, optimizer_state)
        metrics["learning_rate"] = lr
        return (optimizer_state, optax.apply_updates(params, updates), key), metrics

    def _sgd_pass(self, carry, _, data, normalizer_params):
        optimizer_state, params, key = carry
        key, key_perm, key_grad = jax.random.split(key, 3)

        def to_minibatches(x):
            x = jax.random.permutation(key_perm, x)
            return jnp.reshape(x, (self.cfg.num_minibatches, -1) + x.shape[1:])

        step = functools.partial(self._minibatch, normalizer_params=normalizer_params)
        carry = (optimizer_state, params, key_grad)
        (optimizer_state, params, _), metrics = jax.lax.scan(step, carry, jax.tree_util.tree_map(to_minibatches, data))
        return (optimizer_state, params, key), metrics

    def rollout(self, state: LearnerState, env_state):
        """The acting half of an iteration: ``begin_iteration`` (if the env has it), then
        ``unroll_length`` steps of every env under the current policy -> (env_state, data), data one
        row per env ``(envs, T, ...)``. Pure: jit it alone to time it (benchmarks/train_throughput.py)."""
        _, key_unroll, _ = jax.random.split(state.key, 3)
        if hasattr(self.env, "begin_iteration"):
            env_state = self.env.begin_iteration(env_state)
        policy = self._rollout_policy(self.inference_params(state))
        # one unroll of every env per iteration (brax's independent batch_size, several unrolls, is not offered)
        key_generate, _ = jax.random.split(key_unroll)
        env_state, data = acting.generate_unroll(
            self.env, env_state, policy, key_generate, self.cfg.unroll_length, extra_fields=EXTRA_FIELDS
        )
        return env_state, jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), data)

    def update(self, state: LearnerState, data):
        """The learning half: ``num_updates_per_batch`` SGD passes over ``data`` (from ``rollout``),
        then the normaliser update -> (state, metrics)."""
        key, _, key_sgd = jax.random.split(state.key, 3)
        sgd = functools.partial(self._sgd_pass, data=data, normalizer_params=state.normalizer_params)
        (optimizer_state, params, _), metrics = jax.lax.scan(
            sgd, (state.optimizer_state, state.params, key_sgd), (), length=self.cfg.num_updates_per_batch
        )
        normalizer_params = running_statistics.update(state.normalizer_params, data.observation)
        state = LearnerState(
            optimizer_state=optimizer_state, params=params, normalizer_params=normalizer_params, key=key
        )
        out = {"loss": jax.tree_util.tree_map(jnp.mean, metrics), "episodes": episode_sums(data.extras["state_extras"])}
        return state, out

    def _iteration(self, carry, _):
        state, env_state = carry
        env_state, data = self.rollout(state, env_state)
        state, out = self.update(state, data)
        return (state, env_state), out

    def _one_iteration(self, state: LearnerState, env_state):
        (state, env_state), out = self._iteration((state, env_state), None)
        return state, env_state, out

    def epoch(self, state: LearnerState, env_state, iterations: int | None = None):
        """``iterations`` (default ``steps_per_epoch``) PPO iterations; metrics: loss terms averaged
        over the iterations, episode statistics summed."""
        iterations = self.steps_per_epoch if iterations is None else iterations
        outs = []
        for _ in range(iterations):
            state, env_state, out = self.iterate(state, env_state)
            outs.append(out)
        return state, env_state, combine_iterations(outs)


def combine_iterations(outs: list[dict]) -> dict:
    """Per-iteration metrics of ``Learner.iterate`` -> loss terms averaged, episode sums added."""
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *outs)
    return {
        "loss": jax.tree_util.tree_map(jnp.mean, stacked["loss"]),
        "episodes": jax.tree_util.tree_map(jnp.sum, stacked["episodes"]),
    }


def steps_per_epoch(ppo: PPOConfig) -> int:
    """PPO iterations between evaluations: ``num_evals - 1`` evaluations after the initial one."""
    return int(np.ceil(ppo.num_timesteps / (max(ppo.num_evals - 1, 1) * ppo.env_steps_per_iteration)))


def evaluation_env_steps(ppo: PPOConfig) -> list[int]:
    """Where a run from scratch without a time budget evaluates (``train.run``): at 0 (with more than
    one evaluation), every ``steps_per_epoch`` iterations, and at its end, the first iteration at or
    past ``num_timesteps``. A budget ``k * every`` with ``num_evals = k + 1`` evaluates where a longer
    run of the same spacing did, up to there."""
    it = ppo.env_steps_per_iteration
    end = -(-ppo.num_timesteps // it) * it
    every = steps_per_epoch(ppo) * it
    return ([0] if ppo.num_evals > 1 else []) + list(range(every, end, every)) + [end]
