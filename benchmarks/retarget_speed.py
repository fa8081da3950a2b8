#!/usr/bin/env python3
"""Retargeting speed: egohtr-rl's retargeter vs a plain per-frame mink loop as GMR does it.

Both solve the same body targets on the same clip (default: the shipped climbing demo, with its
boxes). The baseline follows GMR's loop: per frame, two IK stages (first the root and feet, then
all bodies), each iterated up to 10 times until the error stops improving, daqp, a configuration
limit only. Prints frames/s, body error and the machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

from egohtr_rl.motion.load import load_human
from egohtr_rl.motion.skeleton_map import load_skeleton_map
from egohtr_rl.retarget._mink import mink
from egohtr_rl.retarget.ik import Solver
from egohtr_rl.retarget.pipeline import RetargetOptions, prepare, retarget
from egohtr_rl.scene.mesh import load_mesh

REPO = Path(__file__).resolve().parent.parent
STAGE1_BODIES = ("pelvis", "left_ankle_roll_link", "right_ankle_roll_link")


def gmr_style_loop(pb, max_iters: int = 10, tol: float = 1e-3) -> np.ndarray:
    """GMR-style: two stages per frame, each up to ``max_iters`` iterations, no warm-start tricks."""
    model, targets = pb.model, pb.targets
    config = mink.Configuration(model)
    tasks = [
        mink.FrameTask(b, "body", position_cost=float(wp), orientation_cost=float(wr), lm_damping=1.0)
        for b, wp, wr in zip(targets.bodies, targets.pos_weight, targets.rot_weight)
    ]
    stage1 = [t for t, b in zip(tasks, targets.bodies) if b in STAGE1_BODIES]
    limits = [mink.ConfigurationLimit(model)]
    solver = Solver(model, targets, (), [], RetargetOptions().ik, pb.human.fps)
    config.update(solver.initial_qpos())
    dt = 1.0 / pb.human.fps
    out = np.zeros((targets.pos_w.shape[0], model.nq))
    for t in range(targets.pos_w.shape[0]):
        for i, task in enumerate(tasks):
            task.set_target(
                mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(targets.rot_w[t, i]), targets.pos_w[t, i])
            )
        for stage in (stage1, tasks):
            prev = np.inf
            for _ in range(max_iters):
                vel = mink.solve_ik(config, stage, dt, "daqp", damping=0.5, limits=limits)
                config.integrate_inplace(vel, dt)
                err = sum(float(np.linalg.norm(task.compute_error(config))) for task in stage)
                if prev - err < tol:
                    break
                prev = err
        out[t] = config.q
    return out


def body_error_mm(pb, qpos: np.ndarray) -> float:
    import mujoco

    data = mujoco.MjData(pb.model)
    ids = [pb.model.body(b).id for b in pb.targets.bodies]
    err = []
    for t in range(len(qpos)):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(pb.model, data)
        err.append(np.linalg.norm(data.xpos[ids] - pb.human_target_pos_w[t], axis=-1))
    return float(np.mean(err)) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--input", type=Path, default=REPO / "assets/demo/climb_box_up_human.npy")
    parser.add_argument("--skeleton", default="holosoma_mocap")
    parser.add_argument("--terrain", type=Path, default=REPO / "assets/demo/climb_boxes.obj")
    args = parser.parse_args()
    smap = load_skeleton_map(args.skeleton)
    human = load_human(args.input, smap)
    mesh = load_mesh(args.terrain) if args.terrain else None
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}"
    )
    print(f"clip: {args.input.name}, {human.num_frames} frames at {human.fps:g} fps ({human.duration_s:.1f} s)")

    t0 = time.perf_counter()
    result = retarget(human, smap, mesh, progress=False)
    ours_s = time.perf_counter() - t0
    pb = prepare(human, smap, mesh)
    n = pb.human.num_frames
    t0 = time.perf_counter()
    qpos = gmr_style_loop(pb)
    base_s = time.perf_counter() - t0
    input_30 = human.duration_s * 30 + 1
    print(f"{'':28s}{'output frames/s':>16s}{'input frames/s @30fps':>24s}{'body error mm':>15s}")
    print(
        f"{'egohtr-rl retarget (stage)':28s}{n / ours_s:16.1f}{input_30 / ours_s:24.1f}"
        f"{result.report['body_error_mm']['mean']:15.1f}"
    )
    print(f"{'GMR-style mink loop (IK)':28s}{n / base_s:16.1f}{input_30 / base_s:24.1f}{body_error_mm(pb, qpos):15.1f}")
    print(f"speed-up: {base_s / ours_s:.2f}x (ours includes contacts, terrain limits and the quality report)")


if __name__ == "__main__":
    main()
