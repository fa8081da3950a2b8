"""Skeleton maps: which human joint drives which G1 body, with what weight; TOML files.

A map names landmarks (root, hips, shoulders, ankles, toes, head) used for scaling and for
building body orientations from joint positions, and a list of ``[[bodies]]`` entries. A map for
raw joint-position files (``.npy``) also carries ``[source]``: joint names, fps, unit, up axis.
Shipped maps live in ``egohtr_rl/skeletons/``; ``--skeleton NAME`` picks one by file stem.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from egohtr_rl.errors import InputError
from egohtr_rl.schema import Table, load_toml, suggestion

FRAMES = ("none", "pelvis", "torso", "left_foot", "right_foot")
LANDMARKS = (
    "root",
    "left_hip",
    "right_hip",
    "spine",
    "neck",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_toe",
    "right_toe",
)


@dataclass(frozen=True)
class BodyTarget:
    """One robot body driven by the mean of one or more human joints."""

    robot: str
    human: tuple[str, ...]
    pos_weight: float
    rot_weight: float
    frame: str  # which orientation frame built from landmarks, or "none"
    offset_m: tuple[float, float, float]  # in the target body frame


@dataclass(frozen=True)
class SourceSpec:
    """How to read a raw joint-position array: names in column order, fps, unit, up axis."""

    joint_names: tuple[str, ...]
    fps: float | None
    unit: str
    up: str


@dataclass(frozen=True)
class SkeletonMap:
    name: str
    path: str
    landmarks: dict[str, str]
    head_top_offset_m: float
    bodies: tuple[BodyTarget, ...]
    source: SourceSpec | None

    def required_joints(self) -> set[str]:
        names = set(self.landmarks.values())
        for b in self.bodies:
            names.update(b.human)
        return names


def shipped_maps() -> list[str]:
    return sorted(p.name[:-5] for p in resources.files("egohtr_rl.skeletons").iterdir() if p.name.endswith(".toml"))


MAP_KEYS = ("name", "source", "landmarks", "bodies")
SOURCE_KEYS = ("joint_names", "fps", "unit", "up")
BODY_KEYS = ("robot", "human", "frame", "pos_weight", "rot_weight", "offset_m")
UNITS = ("auto", "m", "cm", "mm", "inch", "cmu")


def resolve_map_path(name_or_path: str) -> Path:
    """A map file by path, by name in the current directory (``NAME.toml``), or a shipped map by name
    (``-`` and ``_`` alike)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise InputError(p, None, "skeleton map file not found")
        return p
    if Path(f"{name_or_path}.toml").is_file():
        return Path(f"{name_or_path}.toml")
    ref = resources.files("egohtr_rl.skeletons") / f"{name_or_path.replace('-', '_')}.toml"
    if not ref.is_file():
        raise InputError(
            None,
            "--skeleton",
            f"unknown skeleton '{name_or_path}'{suggestion(name_or_path.replace('-', '_'), shipped_maps())}; "
            f"shipped maps: {shipped_maps()}, or pass a map .toml",
        )
    return Path(str(ref))


def _body(t: Table) -> BodyTarget:
    t.only(BODY_KEYS)
    return BodyTarget(
        robot=t.string("robot"),
        human=t.names("human", single_ok=True),
        pos_weight=float(t.number("pos_weight", 1.0, minimum=0)),
        rot_weight=float(t.number("rot_weight", 0.0, minimum=0)),
        frame=t.string("frame", "none", choices=FRAMES),
        offset_m=t.vector("offset_m", 3, (0.0, 0.0, 0.0)),
    )


def load_skeleton_map(name_or_path: str) -> SkeletonMap:
    path = resolve_map_path(name_or_path)
    raw = load_toml(path, "skeleton map").only(MAP_KEYS)
    lm = raw.table("landmarks", required=True).only((*LANDMARKS, "head_top_offset_m"))
    head_top = float(lm.number("head_top_offset_m", 0.1, minimum=0, unit="m"))
    landmarks = {k: lm.string(k) for k in LANDMARKS}
    bodies = [_body(t) for t in raw.tables("bodies")]
    if not bodies:
        raise InputError(path, "bodies", "expected at least one [[bodies]] entry")
    source = None
    if "source" in raw:
        s = raw.table("source").only(SOURCE_KEYS)
        fps = s.number("fps", None, positive=True, unit="frames per second")
        source = SourceSpec(
            s.names("joint_names"),
            None if fps is None else float(fps),
            s.string("unit", "auto", choices=UNITS),
            s.string("up", "auto", choices=("auto", "y", "z")),
        )
    return SkeletonMap(raw.string("name", path.stem), str(path), landmarks, head_top, tuple(bodies), source)


def check_joints(smap: SkeletonMap, joint_names: tuple[str, ...], source: str) -> None:
    missing = sorted(smap.required_joints() - set(joint_names))
    if missing:
        raise InputError(
            source, "joint_names", f"skeleton map '{smap.name}' needs joints {missing} that the motion lacks"
        )


def validate_robot_bodies(smap: SkeletonMap, robot_bodies: tuple[str, ...]) -> None:
    bad = [b.robot for b in smap.bodies if b.robot not in robot_bodies]
    if bad:
        raise InputError(smap.path, "bodies.robot", f"not G1 bodies: {bad}")


def mean_joint(pos_w: np.ndarray, joint_names: tuple[str, ...], names: tuple[str, ...]) -> np.ndarray:
    idx = [joint_names.index(n) for n in names]
    return pos_w[:, idx].mean(axis=1)


def _bone(pos_a: np.ndarray, pos_b: np.ndarray) -> float:
    return float(np.median(np.linalg.norm(pos_a - pos_b, axis=1)))


def bone_height(motion, smap: SkeletonMap) -> float:
    """Ankle-to-head-joint height of the standing skeleton from median bone lengths.

    shin + thigh (mean of both legs) + hip centre -> spine -> neck -> head, so crouching or
    climbing frames do not bias it. Units are the motion's.
    """
    lm = smap.landmarks
    j = motion.joint
    legs = [
        _bone(j(lm[f"{s}_ankle"]), j(lm[f"{s}_knee"])) + _bone(j(lm[f"{s}_knee"]), j(lm[f"{s}_hip"]))
        for s in ("left", "right")
    ]
    hip_mid = 0.5 * (j(lm["left_hip"]) + j(lm["right_hip"]))
    trunk = _bone(j(lm["spine"]), hip_mid) + _bone(j(lm["spine"]), j(lm["neck"])) + _bone(j(lm["neck"]), j(lm["head"]))
    return float(np.mean(legs)) + trunk
