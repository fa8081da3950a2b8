"""Sparse terrains fitted to a clip: stepping stones under its footholds, a beam along its path.

A flat-ground clip becomes a sparse-terrain task: the terrain stands ``height_m`` tall and supports the
robot exactly where the reference's feet stand, and the clip is lifted by ``height_m`` onto it. A
foothold is one stance phase of one foot (a run of the clip's contact labels): the mean position of
that foot's ankle-roll body over the stance.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import trimesh

from egohtr_rl.errors import InputError
from egohtr_rl.motion.contact_labels import contact_segments
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot.g1 import FOOT_BODIES
from egohtr_rl.scene.procedural import box

FOOT_LENGTH_M, FOOT_WIDTH_M = 0.22, 0.1  # G1 sole, with the ankle-roll body near its middle


@dataclass(frozen=True)
class Foothold:
    pos_w: np.ndarray  # (3,) mean ankle-roll position over the stance, m
    foot: str  # body name
    frames: tuple[int, int]  # [start, stop)


def footholds(motion: RobotMotion, min_frames: int = 3) -> list[Foothold]:
    """Every stance of either foot of at least ``min_frames`` frames, in the order they begin."""
    out = []
    for k, body in enumerate(FOOT_BODIES):
        pos = motion.body_pos_w[:, motion.body_index(body)]
        for a, b in contact_segments(motion.contact[:, k]):
            if b - a >= min_frames:
                out.append(Foothold(pos[a:b].mean(0), body, (a, b)))
    if not out:
        raise InputError(motion.source, "contact", "the clip has no foot contact: no foothold to put terrain under")
    return sorted(out, key=lambda f: f.frames[0])


def lifted(motion: RobotMotion, dz_m: float) -> RobotMotion:
    """The clip moved up by ``dz_m`` (joint angles and velocities unchanged); the fitted terrain is
    built in the clip's own world, so its ``terrain_transform_w`` is the identity."""
    return replace(motion, body_pos_w=motion.body_pos_w + np.array([0.0, 0.0, dz_m]), terrain_transform_w=np.eye(4))


def _merge_boxes(boxes: list[np.ndarray], min_gap_m: float) -> list[np.ndarray]:
    """Merge axis-aligned xy boxes (x0, y0, x1, y1) closer than ``min_gap_m`` until none are."""
    boxes = [b.copy() for b in boxes]
    merged = True
    while merged:
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[j]
                gap = max(b[0] - a[2], a[0] - b[2], b[1] - a[3], a[1] - b[3])
                if gap < min_gap_m:
                    boxes[i] = np.concatenate([np.minimum(a[:2], b[:2]), np.maximum(a[2:], b[2:])])
                    del boxes[j]
                    merged = True
                    break
            if merged:
                break
    return boxes


def stones_under_footholds(
    motion: RobotMotion, height_m: float = 0.3, stone_m: float = 0.35, min_gap_m: float = 0.1
) -> tuple[trimesh.Trimesh, RobotMotion]:
    """(terrain, lifted clip): a square stone of side ``stone_m`` under every foothold, stones closer
    than ``min_gap_m`` merged into one, so every gap left is one the robot must step across."""
    half = stone_m / 2
    boxes = [
        np.array([f.pos_w[0] - half, f.pos_w[1] - half, f.pos_w[0] + half, f.pos_w[1] + half])
        for f in footholds(motion)
    ]
    boxes = _merge_boxes(boxes, min_gap_m)
    if len(boxes) < 2:
        raise InputError(
            motion.source,
            "contact",
            "every foothold falls on one stone: the clip does not step far enough for stepping stones",
        )
    stones = [
        box([(x0 + x1) / 2, (y0 + y1) / 2, height_m / 2], [x1 - x0, y1 - y0, height_m]) for x0, y0, x1, y1 in boxes
    ]
    terrain = trimesh.util.concatenate(stones)
    return terrain, lifted(motion, height_m)


def beam_under_path(
    motion: RobotMotion, height_m: float = 0.3, max_width_m: float = 0.45, end_m: float = 0.3
) -> tuple[trimesh.Trimesh, RobotMotion]:
    """(terrain, lifted clip): one straight beam under every foothold, along their principal axis, as
    narrow as the footholds allow (their largest distance from the axis plus a sole's width each side),
    ``end_m`` longer than the outermost footholds at each end. A path too wide for ``max_width_m`` is refused."""
    xy = np.array([f.pos_w[:2] for f in footholds(motion)])
    center = xy.mean(0)
    _, _, vt = np.linalg.svd(xy - center, full_matrices=False)
    axis = vt[0]
    normal = np.array([-axis[1], axis[0]])
    along, across = (xy - center) @ axis, (xy - center) @ normal
    offset = (across.max() + across.min()) / 2
    width = across.max() - across.min() + 2 * FOOT_WIDTH_M
    if width > max_width_m:
        raise InputError(
            motion.source,
            "body_pos_w",
            f"its footholds spread {width:.2f} m across their path; a beam is at most {max_width_m} m wide",
        )
    length = along.max() - along.min() + 2 * end_m
    mid = center + axis * (along.max() + along.min()) / 2 + normal * offset
    rot = np.eye(4)
    rot[:2, :2] = np.column_stack([axis, normal])
    rot[:3, 3] = [mid[0], mid[1], height_m / 2]
    terrain = trimesh.creation.box(extents=[length, width, height_m], transform=rot)
    return terrain, lifted(motion, height_m)


def _stances(motion: RobotMotion) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
    """Both-feet stances: (start, stop, mean foot position, (F, 3) footholds) of each run of frames
    with a foot in contact; a run in which the feet stand at different places (walking) is refused."""
    holds = footholds(motion, min_frames=1)
    stances = []
    for a, b in contact_segments(motion.contact.any(axis=1)):
        group = [f for f in holds if f.frames[0] < b and f.frames[1] > a]
        pos = np.array([f.pos_w for f in group])
        if np.linalg.norm(pos[:, :2] - pos[:, :2].mean(0), axis=1).max() > FOOT_LENGTH_M:
            raise InputError(
                motion.source,
                "contact",
                f"frames {a}-{b}: the feet stand apart along the path (walking); "
                "stairs are fitted to a clip whose feet land together (hops)",
            )
        stances.append((a, b, pos.mean(0), pos))
    return stances


def stairs_under_hops(
    motion: RobotMotion, rise_m: float = 0.12, width_m: float = 1.2, min_tread_m: float = 0.25
) -> tuple[trimesh.Trimesh, RobotMotion]:
    """(terrain, clip): a staircase for a clip of two-footed hops along a line, one step per landing.

    Stance k of the clip lands on step k (``k * rise_m`` above the floor; treads split halfway between
    landings, ``width_m`` wide). The clip is lifted by its step's height while standing and eased
    from one step's height to the next in flight, and ends with the last landing that moves on along
    the path by at least ``min_tread_m`` (a clip that turns back ends there)."""
    stances = _stances(motion)
    origin = stances[0][2][:2]
    axis = stances[min(1, len(stances) - 1)][2][:2] - origin
    if len(stances) < 2 or np.linalg.norm(axis) < min_tread_m:
        raise InputError(motion.source, "contact", "the clip has fewer than two landings that move along a path")
    axis /= np.linalg.norm(axis)
    s = [float((p[:2] - origin) @ axis) for _, _, p, _ in stances]
    keep = 1
    while keep < len(stances) and s[keep] - s[keep - 1] >= min_tread_m:
        keep += 1
    stances, s = stances[:keep], s[:keep]
    last = stances[-1][1]
    t = np.arange(last)
    dz = np.zeros(last)
    for k, (a, b, _, _) in enumerate(stances):
        dz[a:b] = k * rise_m
        if k + 1 < len(stances):  # flight to the next landing: smoothstep from this step's height to the next
            n = stances[k + 1][0] - b
            u = (t[b : b + n] - b + 1) / (n + 1)
            dz[b : b + n] = rise_m * (k + u * u * (3 - 2 * u))
    normal = np.array([-axis[1], axis[0]])
    top_end = float(((stances[-1][3][:, :2] - origin) @ axis).max()) + FOOT_LENGTH_M  # the whole last landing
    edges = [(s[k - 1] + s[k]) / 2 for k in range(1, len(s))] + [top_end]
    steps = []
    for k in range(1, len(s)):
        lo, hi, h = edges[k - 1], edges[k], k * rise_m
        center = origin + axis * (lo + hi) / 2 + normal * float((stances[k][2][:2] - origin) @ normal)
        pose = np.eye(4)
        pose[:2, :2] = np.column_stack([axis, normal])
        pose[:3, 3] = [center[0], center[1], h / 2]
        steps.append(trimesh.creation.box(extents=[hi - lo, width_m, h], transform=pose))
    cut = _first_frames(motion, last)
    pos = cut.body_pos_w + dz[:, None, None] * np.array([0.0, 0.0, 1.0])
    vel = cut.body_lin_vel_w + (np.gradient(dz, 1.0 / motion.fps)[:, None, None] * np.array([0.0, 0.0, 1.0]))
    return trimesh.util.concatenate(steps), replace(
        cut, body_pos_w=pos, body_lin_vel_w=vel, terrain_transform_w=np.eye(4)
    )


def _first_frames(motion: RobotMotion, n: int) -> RobotMotion:
    per_frame = ("joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w", "contact")
    return replace(motion, **{k: getattr(motion, k)[:n] for k in per_frame})
