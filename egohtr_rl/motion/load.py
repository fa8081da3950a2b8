"""Open any supported human-motion file, detecting the format from the extension and contents."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from egohtr_rl.errors import InputError
from egohtr_rl.motion.bvh import load_bvh, parse_bvh
from egohtr_rl.motion.joint_positions import load_joint_positions
from egohtr_rl.motion.kinds import ROBOT_MOTION_FOR_RETARGET
from egohtr_rl.motion.skeleton_map import SkeletonMap, load_skeleton_map, shipped_maps
from egohtr_rl.motion.smplx_npz import FPS_KEYS, SmplxKeys, load_smplx_npz
from egohtr_rl.motion.types import HumanMotion
from egohtr_rl.readers import load_npy, load_npz


@dataclass(frozen=True)
class LoadOptions:
    fps: float | None = None
    unit: str = "auto"
    up: str = "auto"
    fill_nan: bool = False
    smplx_model: str | None = None
    smplx_keys: SmplxKeys = SmplxKeys()


def detect_format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return "bvh"
    if suffix == ".npy":
        return "joint_positions"
    if suffix == ".npz":
        data = load_npz(path, "human-motion npz (SMPL-X)")
        if "joint_pos" in data and "body_pos_w" in data:
            return "robot_npz"
        if data.keys() & {"poses", "pose_body", *FPS_KEYS}:
            return "smplx"
        raise InputError(path, None, f"unknown npz contents {sorted(data)}: expected SMPL-X keys (poses, trans, ...)")
    raise InputError(
        path, None, f"unsupported input '{suffix}': expected .bvh, .npy (joint positions) or .npz (SMPL-X)"
    )


def load_human(path: str | Path, smap: SkeletonMap, options: LoadOptions = LoadOptions()) -> HumanMotion:
    path = Path(path)
    if not path.is_file():
        raise InputError(path, None, "file not found")
    fmt = detect_format(path)
    if fmt == "bvh":
        motion = load_bvh(path, unit=options.unit, up=options.up, fill_nan=options.fill_nan)
        return (
            motion
            if options.fps is None
            else HumanMotion(options.fps, motion.joint_names, motion.pos_w, motion.quat_w, motion.source)
        )
    if fmt == "joint_positions":
        return load_joint_positions(
            path, smap, fps=options.fps, unit=options.unit, up=options.up, fill_nan=options.fill_nan
        )
    if fmt == "smplx":
        return load_smplx_npz(path, options.smplx_model, options.smplx_keys, fps=options.fps, fill_nan=options.fill_nan)
    raise InputError(path, None, ROBOT_MOTION_FOR_RETARGET)


def pick_skeleton_map(name: str, input_path: Path) -> SkeletonMap:
    """A map by name or file, or (``auto``) the shipped map that fits the file's joints."""

    if name != "auto":
        return load_skeleton_map(name)
    if not Path(input_path).is_file():
        raise InputError(input_path, None, "file not found")
    fmt = detect_format(input_path)
    if fmt == "robot_npz":
        raise InputError(input_path, None, ROBOT_MOTION_FOR_RETARGET)
    if fmt == "smplx":
        return load_skeleton_map("smplx")
    if fmt == "bvh":
        names = set(parse_bvh(input_path)[0].names)
    else:
        shape = load_npy(input_path, "joint-position array").shape
        for m in map(load_skeleton_map, shipped_maps()):
            if m.source is not None and len(shape) == 3 and shape[1] == len(m.source.joint_names):
                return m
        raise InputError(
            input_path,
            "skeleton",
            f"no shipped map has {shape[1] if len(shape) == 3 else '?'} joints; pass --skeleton MAP.toml",
        )
    for m in map(load_skeleton_map, shipped_maps()):
        if m.source is None and m.name != "smplx" and m.required_joints() <= names:
            return m
    raise InputError(input_path, "skeleton", "no shipped map matches the joint names; pass --skeleton MAP.toml")
