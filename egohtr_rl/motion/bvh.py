"""BVH reader: any hierarchy and channel order; forward kinematics to world positions and rotations."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egohtr_rl.errors import InputError
from egohtr_rl.motion.joint_positions import check_finite
from egohtr_rl.motion.rotations import axis_angle_matrix, quat_from_matrix
from egohtr_rl.motion.types import HumanMotion
from egohtr_rl.motion.units import METRES_PER_UNIT, check_height, check_unit, detect_unit, detect_up, up_matrix

_AXES = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}


@dataclass(frozen=True)
class BvhSkeleton:
    names: tuple[str, ...]
    parents: tuple[int, ...]  # -1 for the root
    offsets: np.ndarray  # (J, 3) file units
    channels: tuple[tuple[str, ...], ...]  # per joint, e.g. ("Xposition", "Zrotation", ...)
    end_sites: dict[int, np.ndarray]  # joint index -> end-site offset


def parse_bvh(path: str | Path) -> tuple[BvhSkeleton, float, np.ndarray]:
    """Returns the skeleton, the frame rate and the raw channel data (T, C)."""
    path = Path(path)
    try:
        tokens = path.read_text().split()
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(path, None, f"cannot read BVH: {err}") from None
    pos = 0

    def take() -> str:
        nonlocal pos
        if pos >= len(tokens):
            raise InputError(path, "HIERARCHY", "unexpected end of file")
        pos += 1
        return tokens[pos - 1]

    if not tokens or tokens[0] != "HIERARCHY":
        raise InputError(path, "HIERARCHY", "not a BVH file (expected it to start with HIERARCHY)")
    take()
    names, parents, offsets, channels, end_sites = [], [], [], [], {}
    stack: list[int] = []
    while pos < len(tokens) and tokens[pos] != "MOTION":
        tok = take()
        if tok in ("ROOT", "JOINT"):
            names.append(take())
            parents.append(stack[-1] if stack else -1)
            if take() != "{":
                raise InputError(path, names[-1], "expected '{'")
            if take() != "OFFSET":
                raise InputError(path, names[-1], "expected OFFSET")
            try:
                offsets.append([float(take()) for _ in range(3)])
            except ValueError:
                raise InputError(path, f"{names[-1]}.OFFSET", "expected three numbers") from None
            if take() != "CHANNELS":
                raise InputError(path, names[-1], "expected CHANNELS")
            n = int(take())
            ch = tuple(take() for _ in range(n))
            for c in ch:
                if c[0] not in "XYZ" or c[1:] not in ("position", "rotation"):
                    raise InputError(path, f"{names[-1]}.CHANNELS", f"unknown channel '{c}'")
            channels.append(ch)
            stack.append(len(names) - 1)
        elif tok == "End":
            take()  # Site
            take()  # {
            take()  # OFFSET
            end_sites[stack[-1]] = np.array([float(take()) for _ in range(3)])
            take()  # } of the end site
        elif tok == "}":
            if not stack:
                raise InputError(path, "HIERARCHY", "unbalanced '}'")
            stack.pop()
        else:
            raise InputError(path, "HIERARCHY", f"unexpected token '{tok}'")
    if not names:
        raise InputError(path, "HIERARCHY", "no joints")
    take()  # MOTION
    try:
        if take() != "Frames:":
            raise ValueError
        n_frames = int(take())
        if take() != "Frame" or take() != "Time:":
            raise ValueError
        frame_time = float(take())
    except ValueError:
        raise InputError(path, "MOTION", "expected 'Frames: N' and 'Frame Time: dt'") from None
    if frame_time <= 0:
        raise InputError(path, "Frame Time", f"expected a positive frame time, got {frame_time}")
    n_channels = sum(len(c) for c in channels)
    values = tokens[pos:]
    if len(values) != n_frames * n_channels:
        raise InputError(
            path,
            "MOTION",
            f"expected {n_frames} frames x {n_channels} channels = {n_frames * n_channels} values, got {len(values)}",
        )
    try:
        data = np.array(values, dtype=np.float64).reshape(n_frames, n_channels)
    except ValueError:
        raise InputError(path, "MOTION", "non-numeric channel value") from None
    skel = BvhSkeleton(tuple(names), tuple(parents), np.array(offsets), tuple(channels), end_sites)
    fps = 1.0 / frame_time
    if abs(fps - round(fps)) < 0.01:  # frame times are printed rounded (.0083333 for 120 Hz)
        fps = float(round(fps))
    return skel, fps, data


def forward_kinematics(skel: BvhSkeleton, data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions (T, J, 3) and rotations (T, J, 3, 3) in file units and file axes.

    Each joint's local transform is translate(offset + position channels) then the rotation
    channels in the order they are listed (intrinsic), angles in degrees.
    """
    t = data.shape[0]
    nj = len(skel.names)
    pos = np.zeros((t, nj, 3))
    rot = np.zeros((t, nj, 3, 3))
    col = 0
    for j in range(nj):
        local_t = np.broadcast_to(skel.offsets[j], (t, 3)).copy()
        local_r = np.broadcast_to(np.eye(3), (t, 3, 3)).copy()
        for c in skel.channels[j]:
            v = data[:, col]
            col += 1
            if c.endswith("position"):
                local_t += v[:, None] * _AXES[c[0]]
            else:
                local_r = local_r @ axis_angle_matrix(_AXES[c[0]], np.deg2rad(v))
        p = skel.parents[j]
        if p < 0:
            pos[:, j], rot[:, j] = local_t, local_r
        else:
            pos[:, j] = pos[:, p] + np.einsum("tij,tj->ti", rot[:, p], local_t)
            rot[:, j] = rot[:, p] @ local_r
    return pos, rot


def rest_positions(skel: BvhSkeleton) -> np.ndarray:
    """Joint positions with all rotations zero (the rest pose), file units."""
    pos = np.zeros((len(skel.names), 3))
    for j, p in enumerate(skel.parents):
        pos[j] = skel.offsets[j] + (pos[p] if p >= 0 else 0)
    return pos


def load_bvh(path: str | Path, unit: str = "auto", up: str = "auto", fill_nan: bool = False) -> HumanMotion:
    """Read a BVH as a z-up, metre ``HumanMotion`` with world rotations; ``fill_nan`` interpolates
    non-finite channel values over frames (else they are an ``InputError``)."""

    src = str(path)
    skel, fps, data = parse_bvh(path)
    if data.shape[0] < 2:
        raise InputError(src, "MOTION", f"expected at least 2 frames, got {data.shape[0]}")
    data = check_finite(data, src, "MOTION", fill_nan)
    rest = rest_positions(skel)
    # leaf end points included: the skeleton extent of the rest pose along each axis
    ends = [rest[j] + off for j, off in skel.end_sites.items()]
    pts = np.vstack([rest, *ends]) if ends else rest
    extent = pts.max(axis=0) - pts.min(axis=0)
    if up == "auto":
        heads = [j for j, n in enumerate(skel.names) if "head" in n.lower()]
        # a rest pose may be a T-pose, wider than tall: prefer the root -> head direction
        up = detect_up(rest[heads[0]] - rest[0] if heads else extent, src)
    up_m = up_matrix(up, src)
    height_units = float(extent["xyz".index(up)])
    if unit == "auto":
        unit = detect_unit(height_units, src)
    else:
        check_unit(unit, src)
        check_height(height_units * METRES_PER_UNIT[unit], src, unit)
    pos, rot = forward_kinematics(skel, data)
    k = METRES_PER_UNIT[unit]
    pos_w = np.einsum("ij,tnj->tni", up_m, pos) * k
    rot_w = np.einsum("ij,tnjk->tnik", up_m, rot)
    bad = np.unique(np.argwhere(~np.isfinite(pos_w))[:, 0])
    if bad.size:
        raise InputError(src, "MOTION", f"non-finite values at frame(s) {bad[:10].tolist()}")
    return HumanMotion(fps=fps, joint_names=skel.names, pos_w=pos_w, quat_w=quat_from_matrix(rot_w), source=src)
