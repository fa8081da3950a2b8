"""Train one expert: brax PPO over the tracking env; a run directory that a killed run resumes from.

run_dir/config.json (resolved), metrics.csv, events.* (TensorBoard), curve.png, checkpoints/, eval.json.
brax's ``ppo.train`` keeps its optimiser state internally: a resumed run restores the policy, value
and normaliser parameters and the step count, and restarts Adam's moments.
"""

from __future__ import annotations

import csv
import functools
import pickle
import time
from pathlib import Path

import jax
import numpy as np
from tqdm import tqdm

from egohtr_rl.atomic import atomic_open, write_csv, write_json
from egohtr_rl.envs.setup import make_env
from egohtr_rl.envs.wrappers import wrap_for_training
from egohtr_rl.plots import pyplot, save_figure
from egohtr_rl.train.config import RunConfig, to_dict
from egohtr_rl.train.evaluate import make_eval_fn

MAIN_TERMS = ("reward/body_pos", "reward/anchor_pos", "reward/contact")
CSV_FIELDS = ("env_steps", "wall_s", "steps_per_s", "interval_steps_per_s", "success_rate", "success_rate_all_bins", "body_pos_error_mm",
              "contact_agreement_pct", "mean_episode_fraction", "episode_reward")  # fmt: skip


def latest_checkpoint(run_dir: Path) -> Path | None:
    ckpts = sorted((run_dir / "checkpoints").glob("step_*.pkl"))
    return ckpts[-1] if ckpts else None


def load_checkpoint(path: Path) -> dict:
    with open(path, "rb") as f:
        return pickle.load(f)


def save_checkpoint(run_dir: Path, step: int, params, extra: dict) -> Path:
    path = run_dir / "checkpoints" / f"step_{step:012d}.pkl"
    with atomic_open(path) as f:
        pickle.dump({"step": step, "params": jax.device_get(params), **extra}, f)
    return path


def network_factory(cfg: RunConfig):
    from brax.training.agents.ppo import networks as ppo_networks
    from flax import linen

    return functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=cfg.ppo.policy_hidden,
        value_hidden_layer_sizes=cfg.ppo.value_hidden,
        activation=linen.elu,
        policy_obs_key="state",
        value_obs_key="privileged_state",
        init_noise_std=cfg.ppo.init_noise_std,
        distribution_type="normal",
    )


def write_curve(run_dir: Path) -> Path | None:
    rows = read_metrics(run_dir)
    if not rows:
        return None
    plt = pyplot()

    steps = np.array([float(r["env_steps"]) for r in rows])
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
    ax[0].plot(steps, [100 * float(r["success_rate"]) for r in rows], "o-", label="from first frame")
    ax[0].plot(steps, [100 * float(r["success_rate_all_bins"]) for r in rows], "s--", label="from every bin")
    ax[0].set_ylabel("success rate (%)")
    ax[0].set_ylim(-2, 102)
    ax[0].legend()
    ax[1].plot(steps, [float(r["body_pos_error_mm"]) for r in rows], "o-")
    ax[1].set_ylabel("body position error (mm)")
    for a in ax:
        a.set_xlabel("env steps")
        a.grid(alpha=0.3)
    fig.suptitle(run_dir.name)
    return save_figure(fig, run_dir / "curve.png")


def read_metrics(run_dir: Path) -> list[dict]:
    path = run_dir / "metrics.csv"
    if not path.is_file():
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def _append_metrics(run_dir: Path, row: dict) -> None:
    write_csv(run_dir / "metrics.csv", CSV_FIELDS, read_metrics(run_dir) + [row], extrasaction="ignore")


def train(cfg: RunConfig, run_dir: Path, progress: bool = True, env=None) -> dict:
    """Train (or resume) the expert of ``cfg`` in ``run_dir``; returns the final evaluation."""
    from egohtr_rl.train import _compat

    _compat.install()
    from brax.training.agents.ppo import train as ppo

    run_dir.mkdir(parents=True, exist_ok=True)
    write_json(run_dir / "config.json", to_dict(cfg))
    env = env or make_env(cfg.task, cfg.env)
    p = cfg.ppo
    ckpt_path = latest_checkpoint(run_dir)
    ckpt = load_checkpoint(ckpt_path) if ckpt_path else None
    offset = int(ckpt["step"]) if ckpt else 0
    remaining = max(p.num_timesteps - offset, 0)
    writer = _tensorboard(run_dir)
    bar = tqdm(total=p.num_timesteps, initial=offset, unit="step", unit_scale=True, desc=cfg.task.name, disable=None if progress else True)
    state = {"t0": time.perf_counter(), "last": None, "eval_fn": None, "final": {}, "episode_reward": float("nan"), "terms": {}}
    rng = jax.random.PRNGKey(p.seed + 1)

    def progress_fn(step, metrics):
        if "episode/sum_reward" in metrics:
            state["episode_reward"] = float(metrics["episode/sum_reward"])
        state["terms"] = {k: float(metrics[f"episode/{k}"]) for k in MAIN_TERMS if f"episode/{k}" in metrics}
        for k, v in metrics.items():
            if writer is not None and np.ndim(v) == 0:
                writer.add_scalar(k, float(v), offset + step)

    def policy_params_fn(step, make_policy, params):
        total = offset + int(step)
        if state["eval_fn"] is None:
            state["eval_fn"] = make_eval_fn(env, make_policy, p.eval_envs)
        result = jax.device_get(state["eval_fn"](params, jax.random.fold_in(rng, total)))
        now = time.perf_counter()
        wall = now - state["t0"]
        sps = (total - offset) / wall if total > offset else 0.0
        last_step, last_t = state["last"] or (total, now)
        interval = (total - last_step) / (now - last_t) if total > last_step else 0.0  # excludes compile time
        row = {k: float(v) for k, v in result.items() if np.ndim(v) == 0}
        row.update(
            env_steps=total, wall_s=round(wall, 2), steps_per_s=round(sps, 1), interval_steps_per_s=round(interval, 1),
            episode_reward=state["episode_reward"],
        )  # fmt: skip
        _append_metrics(run_dir, row)
        if writer is not None:
            for k, v in row.items():
                writer.add_scalar(f"eval/{k}", float(v), total)
        save_checkpoint(run_dir, total, params, {"metrics": row})
        np.save(run_dir / "eval_qpos.npy", np.asarray(result["qpos_first_env"]))
        state["final"] = row
        state["last"] = (total, time.perf_counter())  # the eval above is not counted in the next interval
        bar.n = total
        bar.set_postfix(SR=f"{100 * row['success_rate']:.0f}%", sps=f"{sps:,.0f}", **{k.split('/')[1]: f"{v:.2f}" for k, v in state["terms"].items()})
        bar.refresh()

    if remaining > 0:
        restore = ckpt["params"] if ckpt else None
        ppo.train(
            environment=env,
            num_timesteps=remaining,
            wrap_env_fn=wrap_for_training,
            episode_length=env.max_episode_steps,
            num_envs=p.num_envs,
            batch_size=p.batch_size,
            unroll_length=p.unroll_length,
            num_minibatches=p.num_minibatches,
            num_updates_per_batch=p.num_updates_per_batch,
            learning_rate=p.learning_rate,
            learning_rate_schedule="ADAPTIVE_KL",
            desired_kl=p.desired_kl,
            entropy_cost=p.entropy_cost,
            discounting=p.discounting,
            gae_lambda=p.gae_lambda,
            clipping_epsilon=p.clipping_epsilon,
            max_grad_norm=p.max_grad_norm,
            normalize_observations=True,
            network_factory=network_factory(cfg),
            seed=p.seed + offset,
            num_evals=p.num_evals,
            run_evals=False,
            log_training_metrics=True,
            num_eval_envs=p.num_envs,
            progress_fn=progress_fn,
            policy_params_fn=policy_params_fn,
            restore_params=restore,
        )
    bar.close()
    final = state["final"] or (ckpt or {}).get("metrics", {})
    write_json(run_dir / "eval.json", final)
    write_curve(run_dir)
    if writer is not None:
        writer.close()
    return final


def _tensorboard(run_dir: Path):
    try:
        from tensorboardX import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(run_dir))
