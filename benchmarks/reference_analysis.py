#!/usr/bin/env python3
"""Why a policy lets go of its reference, per stretch of frames (docs/results/demo_fixes/README.md):

    python benchmarks/reference_analysis.py limits TASK            # the reference against the soft limits
    python benchmarks/reference_analysis.py bodies TASK QPOS.npy   # an episode's per-body errors

``limits``: how often the task's reference lies outside the env's soft joint limits, the joint-limit
penalty that tracking it exactly would pay (weight × excess, per second as the env sums it), the
worst joints, and the joints within 0.05 rad of a hard limit. ``bodies``: an episode's qpos (an
evaluation's ``eval_qpos.npy``, one row per frame from the first) through MuJoCo's kinematics,
each tracked body's orientation and position error against the reference's.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import mujoco
import numpy as np

from egohtr_rl.envs.config import RewardConfig
from egohtr_rl.envs.setup import build_parts
from egohtr_rl.robot import g1
from egohtr_rl.train.config import load_run_config

STRETCHES = ((0, 300), (300, 360), (360, 400), (400, 450), (450, 500), (500, 530), (530, 601))


def limits(parts) -> None:
    model, motion = parts.model, parts.motion
    lower, upper = g1.soft_joint_limits(model, motion.joint_names)
    q = np.asarray(motion.joint_pos)
    excess = np.maximum(lower - q, 0) + np.maximum(q - upper, 0)  # (T, J) rad past the soft limits
    weight = RewardConfig().joint_limit
    print(f"frames with the reference past a soft limit: {int((excess.sum(1) > 0).sum())} of {len(q)}")
    for lo, hi in STRETCHES:
        part = excess[lo:hi]
        if not len(part):
            continue
        worst = np.argsort(-part.mean(0))[:3]
        names = ", ".join(f"{motion.joint_names[k]} {part[:, k].mean():.3f} rad" for k in worst)
        print(
            f"frames {lo}-{hi}: penalty of the reference's pose {abs(weight) * part.sum(1).mean():.2f}/s; worst {names}"
        )
    for j, name in enumerate(motion.joint_names):
        lo_hard, hi_hard = model.jnt_range[model.joint(name).id]
        near = np.minimum(q[:, j] - lo_hard, hi_hard - q[:, j]) < 0.05
        if near.any():
            speed = np.abs(np.asarray(motion.joint_vel)[:, j])
            print(
                f"{name}: within 0.05 rad of a hard limit on {int(near.sum())} frames (first {int(np.argmax(near))}); "
                f"fastest {speed.max():.1f} rad/s at frame {int(speed.argmax())}"
            )


def bodies(parts, qpos_path: Path) -> None:
    model, motion = parts.model, parts.motion
    qpos = np.load(qpos_path)
    data = mujoco.MjData(model)
    ids = [model.body(n).id for n in motion.body_names]
    frames = min(len(qpos), motion.num_frames)
    ori = np.zeros((frames, len(ids)))
    pos = np.zeros((frames, len(ids)))
    for t in range(frames):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        dot = np.abs(np.sum(data.xquat[ids] * np.asarray(motion.body_quat_w[t]), axis=1))
        ori[t] = 2 * np.arccos(np.clip(dot, 0.0, 1.0))
        pos[t] = np.linalg.norm(data.xpos[ids] - np.asarray(motion.body_pos_w[t]), axis=1)
    for lo, hi in STRETCHES:
        if lo >= frames:
            break
        deg = np.degrees(ori[lo:hi].mean(0))
        worst = np.argsort(-deg)[:6]
        names = ", ".join(f"{motion.body_names[k]} {deg[k]:.0f}" for k in worst)
        print(
            f"frames {lo}-{min(hi, frames)}: orientation {deg.mean():.0f} deg, position "
            f"{1e3 * pos[lo:hi].mean():.0f} mm; worst {names}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", choices=["limits", "bodies"])
    parser.add_argument("task", type=Path)
    parser.add_argument("qpos", type=Path, nargs="?", help="bodies: the episode's qpos (.npy)")
    args = parser.parse_args()
    parts = build_parts(load_run_config(args.task).task)
    if args.what == "limits":
        limits(parts)
    elif args.qpos is None:
        parser.error("bodies needs the episode's qpos (.npy)")
    else:
        bodies(parts, args.qpos)


if __name__ == "__main__":
    main()
