#!/usr/bin/env python3
"""Env steps/s of the MJX tracking env alone and of full PPO training, flat ground vs the demo terrain.

Env-only: the batched training wrapper (adaptive resets included) stepped with random actions in a
jitted scan. Full PPO: a short `egohtr_rl.train.run.train`, counted between two evaluations (compile
excluded). Prints the accelerator, its peak memory and the figures.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import jax

from egohtr_rl.envs.setup import make_env
from egohtr_rl.envs.wrappers import AdaptiveStartWrapper
from egohtr_rl.train.config import load_run_config
from egohtr_rl.train.run import read_metrics, train

REPO = Path(__file__).resolve().parent.parent
TASKS = {"flat": REPO / "tasks/flat_cmu_01_01.toml", "demo": REPO / "tasks/climb_box_up.toml"}


def peak_memory_gb() -> float:
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use", 0) / 2**30


def env_only(env, num_envs: int, steps: int = 100) -> float:
    wrapped = AdaptiveStartWrapper(env)
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), num_envs))

    @jax.jit
    def rollout(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (num_envs, env.action_size), minval=-1, maxval=1)
            return wrapped.step(s, a), ()

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    state = rollout(state, jax.random.PRNGKey(1))
    jax.block_until_ready(state.reward)
    t = time.perf_counter()
    state = rollout(state, jax.random.PRNGKey(2))
    jax.block_until_ready(state.reward)
    return num_envs * steps / (time.perf_counter() - t)


def full_ppo(task: Path, num_envs: int, steps: int) -> float:
    cfg = load_run_config(task, {"ppo": {"num_timesteps": steps, "num_envs": num_envs, "num_evals": 3, "eval_envs": 64}})
    with tempfile.TemporaryDirectory() as d:
        train(cfg, Path(d), progress=False)
        rows = read_metrics(Path(d))
    return max(float(r["interval_steps_per_s"]) for r in rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--tasks", nargs="+", choices=list(TASKS), default=list(TASKS), help="flat ground and/or the demo terrain")
    parser.add_argument("--envs", type=int, nargs="*", default=[1024, 4096, 8192, 16384], help="env-only batch sizes (none: skip)")
    parser.add_argument("--ppo-envs", type=int, default=8192)
    parser.add_argument("--ppo-steps", type=int, default=20_000_000)
    parser.add_argument("--skip-ppo", action="store_true")
    args = parser.parse_args()
    dev = jax.devices()[0]
    print(f"device: {dev.device_kind} ({dev.platform}), jax {jax.__version__}")
    for name in args.tasks:
        task = TASKS[name]
        cfg = load_run_config(task)
        env = make_env(cfg.task, cfg.env)
        for n in args.envs:
            sps = env_only(env, n)
            print(f"env-only  {name:13s} {n:6d} envs: {sps:12,.0f} env steps/s  (peak memory {peak_memory_gb():.1f} GiB)", flush=True)
        if not args.skip_ppo:
            sps = full_ppo(task, args.ppo_envs, args.ppo_steps)
            print(f"full PPO  {name:13s} {args.ppo_envs:6d} envs: {sps:12,.0f} env steps/s  (peak memory {peak_memory_gb():.1f} GiB)", flush=True)


if __name__ == "__main__":
    main()
