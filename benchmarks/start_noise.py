#!/usr/bin/env python3
"""Which part of the reset noise makes a policy's first-frame episodes fail
(docs/results/demo_fixes/README.md): a run's latest checkpoint evaluated as ``egohtr-rl eval`` does
it, once with the training reset noise and once with each of its components left out (and once
with none), on the same episodes (the run's evaluation key).

    python benchmarks/start_noise.py RUN [--envs 512] [--physics native] [--out start_noise.csv]

Prints, per variant, the first-frame SR, how many first-frame episodes end before frame 200, and
what ended them, and for the training noise how often episodes fail by the root's horizontal speed
at the start; writes the table as CSV with ``--out``.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import time
from pathlib import Path

import jax
import numpy as np

from egohtr_rl.atomic import write_csv
from egohtr_rl.envs.config import ResetNoise
from egohtr_rl.envs.setup import build_parts, make_env
from egohtr_rl.train.evaluate import evaluation_key, make_eval_fn
from egohtr_rl.train.evaluate_run import load_run, make_inference, on_physics_here

EARLY_FRAME = 200
SPEED_BINS = ((0.0, 0.2), (0.2, 0.3), (0.3, 0.4), (0.4, 0.5), (0.5, 0.6), (0.6, 0.8))  # m/s, root xy at the start


def variants(noise: ResetNoise) -> list[tuple[str, ResetNoise]]:
    """(label, reset noise): the run's own, each component set to 0 in turn, and all of them at 0."""
    out = [("training noise", noise)]
    for f in dataclasses.fields(noise):
        out.append((f"without {f.name}", dataclasses.replace(noise, **{f.name: 0.0})))
    out.append(("none", ResetNoise(**{f.name: 0.0 for f in dataclasses.fields(noise)})))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("--envs", type=int, default=512, help="episodes per variant, half from the first frame")
    parser.add_argument("--physics", default="native")
    parser.add_argument("--only", nargs="*", default=None, help="labels of the variants to run (default: all)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()

    cfg, ckpt = load_run(args.run)
    env_cfg = on_physics_here(cfg, args.physics).env
    parts = build_parts(cfg.task)
    key = evaluation_key(cfg.ppo.seed, int(ckpt["step"]))
    rows = []
    for label, noise in variants(env_cfg.reset_noise):
        if args.only is not None and label not in args.only:
            continue
        t0 = time.perf_counter()
        env = make_env(cfg.task, dataclasses.replace(env_cfg, reset_noise=noise), parts, num_worlds=args.envs)
        eval_fn = make_eval_fn(env, make_inference(cfg, env), args.envs)
        result = jax.device_get(eval_fn(ckpt["params"], key))
        first = np.asarray(result["episode_group"]) == -1
        end = np.asarray(result["episode_end_frame"])[first]
        cause = np.asarray(result["episode_cause"])[first]
        failed = cause >= 0
        early = failed & (end < EARLY_FRAME)
        causes = collections.Counter(env.terminations[c] for c in cause[early])
        row = {
            "variant": label,
            "first_frame_episodes": int(first.sum()),
            "success_rate": round(float(result["success_rate"]), 4),
            f"failed_before_frame_{EARLY_FRAME}": int(early.sum()),
            "median_end_frame_of_those": int(np.median(end[early])) if early.any() else "",
            "ended_by": "; ".join(f"{k} {v}" for k, v in causes.most_common()),
        }
        rows.append(row)
        if label == "training noise":  # how failing depends on the start's horizontal speed
            speed = np.linalg.norm(np.asarray(result["episode_start_root_vel_w"])[first, :2], axis=1)
            for lo, hi in SPEED_BINS:
                inside = (speed >= lo) & (speed < hi)
                if inside.any():
                    share = failed[inside].mean()
                    print(f"  start speed {lo:.1f}-{hi:.1f} m/s: {int(inside.sum())} episodes, {share:.2f} fail")
        print(
            f"{label:>24}: SR {row['success_rate']:.3f}, {row[f'failed_before_frame_{EARLY_FRAME}']} of "
            f"{row['first_frame_episodes']} fail before frame {EARLY_FRAME} ({row['ended_by'] or '-'}), "
            f"{time.perf_counter() - t0:.0f} s",
            flush=True,
        )
    if args.out is not None:
        write_csv(args.out, list(rows[0]), rows)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
