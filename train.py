#!/usr/bin/env python3
"""Main job entry point.

Training (MJX + brax PPO) is not built yet (issue: "train a per-clip G1 expert"). Until it is,
this runs the stage it will start from on the shipped demo task: retarget the human clip onto
the G1 within its robot-scaled terrain and write the reference motion, its quality report and
(with --video) an MP4.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from egohtr_rl.cli import main as cli_main
from egohtr_rl.tasks import load_task

DEMO_TASK = Path(__file__).resolve().parent / "tasks" / "climb_box_up.toml"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", type=Path, default=DEMO_TASK)
    parser.add_argument("--out", type=Path, default=Path("out"))
    parser.add_argument("--video", action="store_true", help="also render the retargeted clip to MP4")
    args = parser.parse_args()
    print("egohtr-rl: training is not implemented yet; running the retargeting demo of the task instead.")
    task = load_task(args.task)
    if task.motion_source is None:
        print(f"{task.path}: task has no motion.source to retarget", file=sys.stderr)
        return 2
    out = args.out / f"{task.name}_g1.npz"
    argv = ["retarget", str(task.motion_source), "--skeleton", task.skeleton, "--out", str(out),
            "--terrain-scale", task.terrain_scale]  # fmt: skip
    if task.terrain_mesh is not None:
        argv += ["--terrain", str(task.terrain_mesh)]
    rc = cli_main(argv)
    if rc == 0 and args.video:
        view = ["view", str(out), "--video", str(out.with_suffix(".mp4"))]
        rc = cli_main(view + (["--terrain", str(task.terrain_mesh)] if task.terrain_mesh else []))
    return rc


if __name__ == "__main__":
    sys.exit(main())
