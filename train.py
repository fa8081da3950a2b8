#!/usr/bin/env python3
"""Main job: train the G1 expert of a task (default: the shipped demo, climbing onto two boxes).

    python train.py                      # demo task; on a machine without a GPU, a CPU smoke run
    python train.py --task tasks/X.toml [--out runs/X] [--smoke] [--steps N] [--set ppo.num_envs=4096]

Same as `egohtr-rl train TASK`. A run directory resumes where it stopped.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from egohtr_rl.cli import main as cli_main

DEMO_TASK = Path(__file__).resolve().parent / "tasks" / "climb_box_up.toml"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", type=Path, default=DEMO_TASK)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--smoke", action="store_true")
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--set", action="append", default=[])
    args = parser.parse_args()
    argv = ["train", str(args.task)]
    smoke = args.smoke
    if not smoke:
        import jax

        if jax.default_backend() == "cpu":
            print("train.py: no GPU found; running the CPU smoke configuration (full training needs a GPU)")
            smoke = True
    if smoke:
        argv.append("--smoke")
    if args.out:
        argv += ["--out", str(args.out)]
    if args.steps:
        argv += ["--steps", str(args.steps)]
    for item in args.set:
        argv += ["--set", item]
    return cli_main(argv)


if __name__ == "__main__":
    sys.exit(main())
