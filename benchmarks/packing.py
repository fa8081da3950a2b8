#!/usr/bin/env python3
"""What packing several training runs onto one GPU buys: aggregate PPO env steps/s of K concurrent
runs (``egohtr-rl ablate --runs-per-device K``), each with ``0.9 / K`` of the GPU's memory, and
of one run at several batch sizes, measured in the same invocation.

Each run is a worker process doing real PPO iterations (env rollout + updates, the learner of
``egohtr-rl train``) of the chosen task. Workers compile first; once every worker of a group is
ready they all start together and count the env steps they finish in ``--seconds``. Prints the
device and, per arrangement, the steps/s of each run and their sum.

    python benchmarks/packing.py --task tasks/climb_box_up.toml --packs 1 2 4 --envs 4096 8192 --seconds 60
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def worker(task: str, num_envs: int, seconds: float, sync_dir: Path, index: int) -> None:
    import jax

    from egohtr_rl.cache import enable_jax_compilation_cache
    from egohtr_rl.quiet import quiet_third_party

    quiet_third_party()
    from egohtr_rl.envs.setup import make_env
    from egohtr_rl.envs.wrappers import AdaptiveStartWrapper
    from egohtr_rl.train.config import load_run_config
    from egohtr_rl.train.learner import Learner, steps_per_epoch

    enable_jax_compilation_cache()
    cfg = load_run_config(task, {"ppo": {"num_envs": num_envs, "seed": index}})
    batched = AdaptiveStartWrapper(make_env(cfg.task, cfg.env))
    learner = Learner(batched, cfg.ppo, steps_per_epoch(cfg.ppo))
    state = learner.init(cfg.ppo.seed)
    env_state = learner.reset(jax.random.split(jax.random.PRNGKey(index), num_envs))
    state, env_state, out = learner.iterate(state, env_state)  # compile
    jax.block_until_ready(out)
    (sync_dir / f"ready_{index}").touch()
    while not (sync_dir / "go").exists():
        time.sleep(0.05)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        state, env_state, out = learner.iterate(state, env_state)
        jax.block_until_ready(out)
        steps += cfg.ppo.env_steps_per_iteration
    elapsed = time.perf_counter() - t0
    (sync_dir / f"result_{index}.json").write_text(json.dumps({"steps": steps, "seconds": elapsed}))


def run_group(task: str, k: int, num_envs: int, seconds: float) -> list[float]:
    """Steps/s of each of ``k`` concurrent workers."""
    with tempfile.TemporaryDirectory() as d:
        sync = Path(d)
        env = dict(os.environ)
        if k > 1:
            env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{0.9 / k:.3f}")  # as the queue does
        procs = [
            subprocess.Popen(
                [
                    sys.executable,
                    __file__,
                    "--worker",
                    str(i),
                    "--task",
                    task,
                    "--envs",
                    str(num_envs),
                    "--seconds",
                    str(seconds),
                    "--sync",
                    d,
                ],
                env=env,
            )
            for i in range(k)
        ]
        while not all((sync / f"ready_{i}").exists() for i in range(k)):
            if any(p.poll() not in (None, 0) for p in procs):
                raise SystemExit(f"a worker failed (K={k}, {num_envs} envs)")
            time.sleep(0.2)
        (sync / "go").touch()
        for p in procs:
            p.wait()
        results = [json.loads((sync / f"result_{i}.json").read_text()) for i in range(k)]
    return [r["steps"] / r["seconds"] for r in results]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default=str(REPO / "tasks" / "climb_box_up.toml"))
    parser.add_argument("--packs", type=int, nargs="+", default=[1, 2, 4], help="concurrent runs per GPU")
    parser.add_argument("--envs", type=int, nargs="+", default=[4096, 8192], help="envs per run")
    parser.add_argument("--seconds", type=float, default=60.0, help="measured window per arrangement")
    parser.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--sync", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker is not None:
        worker(args.task, args.envs[0], args.seconds, args.sync, args.worker)
        return
    if min(args.packs) < 1 or min(args.envs) < 1 or args.seconds <= 0:
        parser.error("--packs and --envs must be >= 1 and --seconds > 0")
    import jax

    dev = jax.devices()[0]
    print(f"device: {dev.device_kind} ({dev.platform}), jax {jax.__version__}; task {Path(args.task).name}", flush=True)
    for n in args.envs:
        for k in args.packs:
            each = run_group(args.task, k, n, args.seconds)
            print(
                f"{k} run(s) x {n:6d} envs: {sum(each):12,.0f} env steps/s in all  (each: "
                f"{', '.join(f'{s:,.0f}' for s in each)})",
                flush=True,
            )


if __name__ == "__main__":
    main()
