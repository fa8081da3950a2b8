"""The project's PPO learner learns a control task with a known optimum, and fails it when broken.

Cart-pole balancing (``tests/train/cartpole.py``): the optimal return is the episode cap. The same
``Learner`` as G1 training (brax's PPO loss and GAE, the running normaliser, the KL-adapted learning
rate, the clipped value loss, the actor/critic observation keys) must bring the greedy policy to at
least 95 % of the cap at one of its 4 evaluations within 163,840 env steps (the best evaluation, as
the paper's Max SR: a greedy cart-pole policy oscillates between evaluations, and where it stands
at one of them differs between CPUs, e.g. 187 or 200 of 200 after the 4th), and end at least twice
as long as the untrained policy (seed 0; about 15 s on a 2-core CPU). With the sign of the
advantages flipped (a PPO bug) the same run must never get near the cap and end no better than the
untrained policy.
"""

from __future__ import annotations

import jax
from brax.training.agents.ppo import losses as ppo_losses

from egohtr_rl.train.config import PPOConfig
from egohtr_rl.train.learner import Learner
from tests.train.cartpole import MAX_STEPS, CartPole, greedy_episode_length

PPO = PPOConfig(
    num_envs=128,
    num_minibatches=4,
    unroll_length=32,
    num_updates_per_batch=4,
    learning_rate=1e-3,
    entropy_cost=1e-3,
    discounting=0.99,
    policy_hidden=(32, 32),
    value_hidden=(32, 32),
    init_noise_std=1.0,
)
ITERATIONS_PER_EPOCH = 10
EPOCHS = 4  # 4 * 10 * 128 * 32 = 163,840 env steps
SOLVED_FRACTION = 0.95


def train(seed: int = 0) -> tuple[float, list[float], int]:
    """(greedy mean episode length before, after each epoch, env steps) of a short cart-pole run."""
    learner = Learner(CartPole(), PPO, steps_per_epoch=ITERATIONS_PER_EPOCH)
    state = learner.init(seed)
    env_state = learner.reset(jax.random.split(jax.random.PRNGKey(seed + 1), PPO.num_envs))
    before = greedy_episode_length(learner.make_policy, learner.inference_params(state))
    after = []
    for _ in range(EPOCHS):
        state, env_state, _ = learner.epoch(state, env_state)
        after.append(float(greedy_episode_length(learner.make_policy, learner.inference_params(state))))
    return before, after, EPOCHS * learner.env_steps_per_epoch


def test_ppo_balances_the_cart_pole():
    before, after, steps = train()
    assert steps == 163_840
    assert before < 0.5 * MAX_STEPS, before  # the untrained policy does not already solve it
    assert max(after) >= SOLVED_FRACTION * MAX_STEPS and after[-1] >= 2 * before, (before, after)


def test_flipped_advantages_do_not_learn(monkeypatch):
    """The test above can fail: with a sign error in the advantages PPO pushes away from good actions."""
    gae = ppo_losses.compute_gae

    def flipped(*args, **kwargs):
        returns, advantages = gae(*args, **kwargs)
        return returns, -advantages

    monkeypatch.setattr(ppo_losses, "compute_gae", flipped)  # compute_ppo_loss looks it up at trace time
    before, after, _ = train()
    assert after[-1] <= before, (before, after)
    assert max(after) < SOLVED_FRACTION * MAX_STEPS, (before, after)
