"""PPO options (BeyondMimic's settings) and the resolved run configuration read from a task file."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from egohtr_rl.envs.config import EnvConfig
from egohtr_rl.envs.terms import TermError, check_terms
from egohtr_rl.errors import InputError
from egohtr_rl.schema import Table, load_toml, override_dataclass
from egohtr_rl.tasks import TaskSpec, load_task


@dataclass(frozen=True)
class PPOConfig:
    num_timesteps: int = 200_000_000
    num_envs: int = 8192
    unroll_length: int = 24  # steps per env per update (BeyondMimic)
    num_minibatches: int = 4
    num_updates_per_batch: int = 5  # epochs
    learning_rate: float = 1e-3
    desired_kl: float = 0.01  # adaptive learning rate on KL
    entropy_cost: float = 0.005
    discounting: float = 0.99
    gae_lambda: float = 0.95
    clipping_epsilon: float = 0.2
    # value loss as rsl_rl (BeyondMimic, mjlab): coef * mean(max((V - R)^2, (V_clipped - R)^2)),
    # V clipped to within clipping_epsilon of the rollout's value (brax's default: 0.5 * 0.5, unclipped)
    value_loss_coef: float = 1.0
    clip_value_loss: bool = True
    max_grad_norm: float = 1.0
    policy_hidden: tuple[int, ...] = (512, 256, 128)
    value_hidden: tuple[int, ...] = (512, 256, 128)
    init_noise_std: float = 1.0
    num_evals: int = 30  # evaluations over the run; with a time budget, also spread over the budget
    eval_envs: int = 256
    seed: int = 0

    @property
    def batch_size(self) -> int:
        """Transitions per minibatch / unroll_length: one unroll per env per update."""
        return self.num_envs // self.num_minibatches

    @property
    def env_steps_per_iteration(self) -> int:
        """Env steps collected by one PPO iteration (one update of ``num_minibatches`` minibatches)."""
        return self.batch_size * self.num_minibatches * self.unroll_length


@dataclass(frozen=True)
class RunConfig:
    task: TaskSpec
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)


# PPO counts that must be at least 1 (the rest of the integers must be >= 0).
_POSITIVE_PPO = ("num_timesteps", "num_envs", "unroll_length", "num_minibatches", "num_updates_per_batch", "eval_envs")


def _check_ppo(ppo: PPOConfig, source: str) -> PPOConfig:
    for f in dataclasses.fields(ppo):
        v = getattr(ppo, f.name)
        if isinstance(v, bool):
            continue
        if isinstance(v, (int, float)) and v < (1 if f.name in _POSITIVE_PPO else 0):
            raise InputError(source, f"ppo.{f.name}", f"expected {'>= 1' if f.name in _POSITIVE_PPO else '>= 0'}, got {v!r}")
        if isinstance(v, tuple) and (not v or min(v) < 1):
            raise InputError(source, f"ppo.{f.name}", f"expected a non-empty list of layer sizes >= 1, got {list(v)}")
    if ppo.num_envs % ppo.num_minibatches:
        raise InputError(source, "ppo.num_envs", f"must be divisible by num_minibatches ({ppo.num_minibatches})")
    return ppo


def _check_env(env: EnvConfig, source: str) -> EnvConfig:
    """Every observation and reward term named is registered (``egohtr_rl/envs/terms.py``)."""

    try:
        check_terms(env)
    except TermError as err:
        raise InputError(source, err.field, err.message) from None
    return env


def load_run_config(path: str | Path, overrides: dict | None = None, overrides_source: str = "<overrides>") -> RunConfig:
    """A task file's [env] and [ppo] tables over the defaults, then ``overrides`` (same layout) read
    from ``overrides_source`` (named in errors); unknown keys and wrong types are ``InputError``s."""
    task = load_task(path)
    raw = load_toml(path, "task file")
    env = override_dataclass(EnvConfig(), raw.table("env"))
    ppo = override_dataclass(PPOConfig(), raw.table("ppo"))
    if "seed" in raw:
        ppo = dataclasses.replace(ppo, seed=raw.number("seed", integer=True, minimum=0))
    ppo = _check_ppo(ppo, str(path))
    env = _check_env(env, str(path))
    over = Table(overrides or {}, overrides_source).only(("env", "ppo"))
    env = _check_env(override_dataclass(env, over.table("env")), overrides_source)
    ppo = _check_ppo(override_dataclass(ppo, over.table("ppo")), overrides_source)
    return RunConfig(task, env, ppo)


def to_dict(cfg: RunConfig) -> dict:
    out = dataclasses.asdict(cfg)
    out["task"] = {k: (str(v) if v is not None else None) for k, v in out["task"].items()}
    return out
