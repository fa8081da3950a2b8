#!/usr/bin/env python3
"""Does PPO move the G1 in the right direction? The untrained policy against a short training.

Trains the flat-ground clip (`tasks/flat_cmu_01_01.toml`) for ``--steps`` env steps (a few CPU
minutes) with a small network and batch, evaluating (the default noisy whole-clip evaluation, plus the
noise-free episode) before the first update and at the end, and prints, before and after: the fraction of the clip the
first-frame episodes survive, the frame they reach and the body-position error while alive (and,
after, the training episodes' mean length). Success is not expected in minutes; the direction is. Writes the
figures as JSON (``--out``) with the machine they ran on.

    python benchmarks/learning_direction.py [--steps 61440] [--out learning_direction.json]
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

from egohtr_rl.cache import enable_jax_compilation_cache

REPO = Path(__file__).resolve().parent.parent
TASK = REPO / "tasks" / "flat_cmu_01_01.toml"
# A CPU-sized run: 64 envs (batches of 64 run on this 2-core machine's jaxlib), small networks.
OVERRIDES = {
    "ppo": {
        "num_timesteps": 61_440,
        "num_envs": 64,
        "num_minibatches": 4,
        "unroll_length": 24,
        "num_updates_per_batch": 4,
        "num_evals": 2,
        "eval_envs": 16,
        "policy_hidden": [128, 128],
        "value_hidden": [128, 128],
        "learning_rate": 1e-3,
    },
    "env": {"max_episode_s": 4.0},
}
FIELDS = (
    "mean_episode_fraction",
    "mean_end_frame",
    "body_pos_error_mm",
    "success_rate",
    "success_noise_free",
    "noise_free_end_frame",
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=OVERRIDES["ppo"]["num_timesteps"], help="env steps of training")
    parser.add_argument("--out", type=Path, default=None, help="also write the figures to this JSON file")
    args = parser.parse_args()
    if args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    enable_jax_compilation_cache()
    from egohtr_rl.quiet import quiet_third_party

    quiet_third_party()
    import jax

    from egohtr_rl.train.config import load_run_config
    from egohtr_rl.train.metrics_file import read_metrics
    from egohtr_rl.train.presets import merge
    from egohtr_rl.train.run import train

    cfg = load_run_config(TASK, merge(OVERRIDES, {"ppo": {"num_timesteps": args.steps}}))
    t = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        train(cfg, Path(d), progress=True)
        rows = read_metrics(Path(d))
    before, after = rows[0], rows[-1]
    dev = jax.devices()[0]
    out = {
        "device": f"{dev.device_kind} ({dev.platform}), {platform.node()}, jax {jax.__version__}",
        "task": TASK.name,
        "overrides": OVERRIDES,
        "wall_s": round(time.perf_counter() - t, 1),
        "env_steps": int(float(after["env_steps"])),
        "before": {k: float(before[k]) for k in FIELDS},
        "after": {k: float(after[k]) for k in FIELDS} | {"train_episode_length": float(after["episode_length"])},
    }
    print(f"device: {out['device']}; {out['env_steps']:,} env steps in {out['wall_s']:.0f} s")
    for k in FIELDS:
        print(f"  {k:24s} before {out['before'][k]:10.3f}   after {out['after'][k]:10.3f}")
    print(f"  training episodes' mean length at the end: {out['after']['train_episode_length']:.1f} steps")
    if args.out is not None:
        from egohtr_rl.atomic import write_json

        write_json(args.out, out)


if __name__ == "__main__":
    main()
