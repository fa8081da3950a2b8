"""PPO options (BeyondMimic's settings) and the resolved run configuration read from a task file."""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from egohtr_rl.envs.config import EnvConfig
from egohtr_rl.errors import InputError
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


def _override(obj, table: dict, where: str, path: str):
    """A copy of the frozen dataclass ``obj`` with keys of ``table`` replaced; unknown keys are errors."""
    names = {f.name: f for f in dataclasses.fields(obj)}
    changes = {}
    for key, value in table.items():
        if key not in names:
            raise InputError(path, f"{where}.{key}", f"unknown option; expected one of {sorted(names)}")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise InputError(path, f"{where}.{key}", "expected a table")
            changes[key] = _override(current, value, f"{where}.{key}", path)
        else:
            if isinstance(current, tuple):
                value = tuple(value)
            elif isinstance(current, bool) and not isinstance(value, bool):
                raise InputError(path, f"{where}.{key}", f"expected true or false, got {value!r}")
            elif isinstance(current, (int, float)) and not isinstance(current, bool):
                if not isinstance(value, (int, float)) or isinstance(value, bool):
                    raise InputError(path, f"{where}.{key}", f"expected a number, got {value!r}")
                value = type(current)(value)
            changes[key] = value
    return dataclasses.replace(obj, **changes)


def load_run_config(path: str | Path, overrides: dict | None = None) -> RunConfig:
    """A task file's [env] and [ppo] tables over the defaults, then ``overrides`` (same layout)."""
    task = load_task(path)
    raw = tomllib.loads(Path(path).read_text())
    env = _override(EnvConfig(), raw.get("env", {}), "env", str(path))
    ppo = _override(PPOConfig(), raw.get("ppo", {}), "ppo", str(path))
    if "seed" in raw:
        ppo = dataclasses.replace(ppo, seed=int(raw["seed"]))
    for section, value in (overrides or {}).items():
        if section == "env":
            env = _override(env, value, "env", "<overrides>")
        elif section == "ppo":
            ppo = _override(ppo, value, "ppo", "<overrides>")
    if ppo.num_envs % ppo.num_minibatches:
        raise InputError(path, "ppo.num_envs", f"must be divisible by num_minibatches ({ppo.num_minibatches})")
    return RunConfig(task, env, ppo)


def to_dict(cfg: RunConfig) -> dict:
    out = dataclasses.asdict(cfg)
    out["task"] = {k: (str(v) if v is not None else None) for k, v in out["task"].items()}
    return out
