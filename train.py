#!/usr/bin/env python3
"""Main job: train the G1 expert of a task (default: the shipped demo, climbing onto two boxes).

    python train.py                      # demo task, 15 min of training (on a GPU: MJX; else the CPU)
    python train.py --task tasks/X.toml [--out runs/X] [--smoke] [--steps N] [--set ppo.num_envs=4096]
                    [--time-budget-min M]   # and every other `egohtr-rl train` option

Same as `egohtr-rl train TASK`, except that the demo task stops after DEMO_BUDGET_MIN minutes of
training wall-clock (compilation included) unless --time-budget-min says otherwise, and that on a
machine without a GPU it trains with `--cpu`: MuJoCo's C physics on every core this process may
use, with a CPU-sized batch and networks. A run directory resumes where it stopped.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from egohtr_rl.cache import enable_jax_compilation_cache
from egohtr_rl.cli import main as cli_main

DEMO_TASK = Path(__file__).resolve().parent / "tasks" / "climb_box_up.toml"
DEMO_BUDGET_MIN = 15.0  # the demo stops by wall-clock; its ppo.num_timesteps is a ceiling beyond 15 min


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Any other option goes to `egohtr-rl train` (see `egohtr-rl train --help`).",
    )
    parser.add_argument("--task", type=Path, default=DEMO_TASK)
    parser.add_argument("--smoke", action="store_true")
    args, rest = parser.parse_known_args()
    enable_jax_compilation_cache()  # before JAX is imported
    smoke = args.smoke
    if "--cpu" not in rest:
        import jax

        if jax.default_backend() == "cpu":
            rest.insert(0, "--cpu")
            if not smoke:
                print(cpu_note(), flush=True)
    if not smoke and args.task.resolve() == DEMO_TASK and not any(a.startswith("--time-budget-min") for a in rest):
        rest += ["--time-budget-min", str(DEMO_BUDGET_MIN)]
    return cli_main(["train", str(args.task), *(["--smoke"] if smoke else []), *rest], program=True)


def cpu_note() -> str:
    """What train.py does on a machine without a GPU (the CPU preset, its thread count)."""
    from egohtr_rl.envs.native import usable_cores
    from egohtr_rl.train.presets import CPU

    ppo = CPU["ppo"]
    return (
        f"train.py: no GPU found; training on the CPU (--cpu): MuJoCo's C physics on {usable_cores()} threads, "
        f"{ppo['num_envs']} envs, {'-'.join(map(str, ppo['policy_hidden']))} networks, "
        f"{ppo['eval_envs']} evaluation episodes"
    )


if __name__ == "__main__":
    sys.exit(main())
