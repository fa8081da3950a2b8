"""``egohtr-rl eval RUN``: rebuild the run's env and policy from its directory and evaluate them."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import numpy as np
from brax.training.agents.ppo import networks as ppo_networks
from tqdm import tqdm

from egohtr_rl.envs.native import usable_cores
from egohtr_rl.envs.physics import resolve_physics
from egohtr_rl.envs.setup import make_env
from egohtr_rl.errors import InputError
from egohtr_rl.render import render_qpos
from egohtr_rl.train.checkpoint import latest_checkpoint, load_checkpoint
from egohtr_rl.train.config import read_run_config, with_env_overrides
from egohtr_rl.train.eval_report import write_eval_outputs
from egohtr_rl.train.evaluate import evaluation_key, make_eval_fn, noise_free_rollout
from egohtr_rl.train.learner import make_networks


def load_run(run_dir: Path, allow_changed_reference: bool = False):
    """(RunConfig, checkpoint dict) of a run directory, from its own records (``read_run_config``); a
    missing, empty or corrupt config.json or checkpoint is an ``InputError``."""
    if not run_dir.is_dir():
        raise InputError(
            run_dir, None, "run directory not found" if not run_dir.exists() else "expected a run directory, got a file"
        )
    cfg = read_run_config(run_dir, allow_changed_reference)
    ckpt_path = latest_checkpoint(run_dir)
    if ckpt_path is None:
        raise InputError(run_dir, "checkpoints", "no checkpoint in this run directory (train it first)")
    return cfg, load_checkpoint(ckpt_path)


def on_physics_here(cfg, physics: str):
    """``cfg`` evaluated on ``physics`` (``auto`` resolved) with this machine's CPU threads, e.g. a GPU
    run on a laptop."""
    env_cfg = dataclasses.replace(cfg.env, physics=physics, native_threads=usable_cores())
    return dataclasses.replace(cfg, env=resolve_physics(env_cfg))


def make_inference(cfg, env):
    """brax's make_policy for this run's networks and the env's observation sizes."""

    return ppo_networks.make_inference_fn(make_networks(cfg.ppo, env.observation_size, env.action_size))


def evaluate_run(
    run_dir: Path,
    num_envs: int = 256,
    video: Path | None = None,
    noisy: bool = True,
    allow_changed_reference: bool = False,
    physics: str | None = None,
    env_overrides: dict | None = None,
) -> dict:
    """Evaluate the latest checkpoint (see ``egohtr_rl.train.evaluate``) on the run's physics or
    ``physics``, under the run's env options or those with ``env_overrides`` (``{"env": {...}}``, as
    ``--set`` parses) over them; writes eval.json (which records the overrides), eval_bins.csv,
    eval_bins.png and eval_steps.csv into the run directory and returns eval.json's content."""

    cfg, ckpt = load_run(run_dir, allow_changed_reference)
    if env_overrides:
        cfg = with_env_overrides(cfg, env_overrides)
    if physics is not None:
        cfg = on_physics_here(cfg, physics)
    env = make_env(
        cfg.task, cfg.env, num_worlds=num_envs
    )  # the run's own reference (a noisy copy for a noise ablation)
    with tqdm(desc="eval", unit="step", disable=None, leave=False) as bar:

        def progress(done, horizon, running):  # called from the device while the evaluation runs
            bar.total = int(horizon)
            bar.set_postfix_str(f"{int(running)} of {num_envs + 1} episodes running", refresh=False)
            bar.update(max(0, int(done) - bar.n))  # callbacks may arrive out of order

        eval_fn = make_eval_fn(env, make_inference(cfg, env), num_envs, noisy=noisy, progress=progress)
        result = jax.device_get(eval_fn(ckpt["params"], evaluation_key(cfg.ppo.seed, int(ckpt["step"]))))
    extra = {"checkpoint_step": int(ckpt["step"]), "eval_envs": num_envs, "noise": "training" if noisy else "none"}
    extra["physics"] = cfg.env.physics
    if env_overrides:
        extra["env_overrides"] = env_overrides["env"]
    out = write_eval_outputs(run_dir, result, env, extra)
    if video is not None:
        render_rollout(env, noise_free_rollout(result), video)
        out["video"] = str(video)
    return out


def render_rollout(env, qpos: np.ndarray, path: Path) -> Path:
    """MP4 of a rollout's qpos (the env's model, terrain included)."""

    return render_qpos(env.mj_model, qpos, 1.0 / env.dt_s, path)
