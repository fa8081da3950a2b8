"""``egohtr-rl eval RUN``: rebuild the run's env and policy from its directory and evaluate them."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np

from egohtr_rl.errors import InputError


def load_run(run_dir: Path):
    """(RunConfig, checkpoint dict) of a run directory; a clear error when there is no checkpoint."""
    from egohtr_rl.train.config import load_run_config
    from egohtr_rl.train.run import latest_checkpoint, load_checkpoint

    cfg_path = run_dir / "config.json"
    if not cfg_path.is_file():
        raise InputError(run_dir, "config.json", "not a run directory (no config.json)")
    ckpt_path = latest_checkpoint(run_dir)
    if ckpt_path is None:
        raise InputError(run_dir, "checkpoints", "no checkpoint in this run directory (train it first)")
    raw = json.loads(cfg_path.read_text())
    cfg = load_run_config(raw["task"]["path"], {"env": raw["env"], "ppo": raw["ppo"]})
    return cfg, load_checkpoint(ckpt_path)


def make_inference(cfg, env):
    """brax's make_policy for this run's networks and the env's observation sizes."""
    from brax.training.agents.ppo import networks as ppo_networks

    from egohtr_rl.train.learner import make_networks

    return ppo_networks.make_inference_fn(make_networks(cfg.ppo, env.observation_size, env.action_size))


def evaluate_run(run_dir: Path, num_envs: int = 256, video: Path | None = None, reset_noise: bool = False) -> dict:
    """Evaluate the latest checkpoint (see ``egohtr_rl.train.evaluate``); writes eval.json,
    eval_bins.csv and eval_bins.png into the run directory and returns eval.json's content."""
    from egohtr_rl.envs.setup import make_env
    from egohtr_rl.train.eval_report import write_eval_outputs
    from egohtr_rl.train.evaluate import make_eval_fn

    cfg, ckpt = load_run(run_dir)
    env = make_env(cfg.task, cfg.env)
    eval_fn = make_eval_fn(env, make_inference(cfg, env), num_envs, reset_noise=reset_noise)
    result = jax.device_get(eval_fn(ckpt["params"], jax.random.PRNGKey(123)))
    extra = {"checkpoint_step": int(ckpt["step"]), "eval_envs": num_envs, "reset_noise": reset_noise}
    out = write_eval_outputs(run_dir, result, np.asarray(env.frame_bins), 1.0 / env.dt_s, extra)
    if video is not None:
        render_rollout(env, np.asarray(result["qpos_first_env"]), video)
        out["video"] = str(video)
    return out


def render_rollout(env, qpos: np.ndarray, path: Path) -> Path:
    """MP4 of a rollout's qpos (the env's model, terrain included)."""
    from egohtr_rl.render import render_qpos

    return render_qpos(env.mj_model, qpos, 1.0 / env.dt_s, path)
