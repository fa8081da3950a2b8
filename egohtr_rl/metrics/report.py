"""Pair two motions by joint name and write the metrics report (table, JSON, per-segment CSV, PNG)."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egohtr_rl.atomic import atomic_paths, write_csv, write_json
from egohtr_rl.errors import InputError
from egohtr_rl.g1motion.robot_io import read_npz
from egohtr_rl.metrics.motion_metrics import JointSet, MetricOptions, apply_lag, compute_metrics, estimate_lag_frames
from egohtr_rl.motion.load import LoadOptions, detect_format, load_human, pick_skeleton_map
from egohtr_rl.motion.resample import lerp_frames, sample_times
from egohtr_rl.motion.skeleton_map import load_skeleton_map, mean_joint
from egohtr_rl.plots import pyplot, save_figure
from egohtr_rl.readers import npz_keys
from egohtr_rl.retarget.scaling import apply_transform
from egohtr_rl.schema import load_toml

# Fewest overlapping frames the metrics are defined on (jitter: a third difference needs 4).
MIN_FRAMES = 4
# Role names recognised without a map, in GT naming.
ROLE_CANDIDATES = {
    "left_hip": ("LeftUpLeg", "left_hip", "left_hip_roll_link", "LHipJoint"),
    "right_hip": ("RightUpLeg", "right_hip", "right_hip_roll_link", "RHipJoint"),
    "left_foot": ("LeftFoot", "left_ankle", "left_ankle_roll_link"),
    "right_foot": ("RightFoot", "right_ankle", "right_ankle_roll_link"),
}


@dataclass(frozen=True)
class Sequence:
    names: tuple[str, ...]
    pos_w: np.ndarray  # (T, J, 3) m
    fps: float
    source: str


def sequence_from_file(
    path: Path, skeleton: str = "auto", unit: str = "auto", up: str = "auto", smplx_model=None
) -> Sequence:
    if not path.is_file():
        raise InputError(path, None, "file not found")
    if path.suffix == ".npz" and detect_format(path) == "robot_npz":
        m = read_npz(path)
        return Sequence(m.body_names, m.body_pos_w, m.fps, str(path))
    smap = pick_skeleton_map(skeleton, path)
    h = load_human(path, smap, LoadOptions(unit=unit, up=up, smplx_model=smplx_model))
    return Sequence(h.joint_names, h.pos_w, h.fps, str(path))


ROLE_KEYS = ("left_hip", "right_hip", "left_foot", "right_foot", "feet")


def load_joint_map(path: Path) -> tuple[dict[str, str], dict[str, object]]:
    """TOML: ``[joints] pred_name = "gt_name"`` and optional ``[roles]`` (left_hip, right_hip, feet)."""
    raw = load_toml(path, "joint map").only(("joints", "roles"))
    joints = raw.table("joints", required=True)
    if not joints.raw:
        raise joints.error(None, 'expected a [joints] table of pred_name = "gt_name"')
    pairs = {k: joints.string(k) for k in joints.keys()}
    r = raw.table("roles").only(ROLE_KEYS)
    roles: dict[str, object] = {k: r.string(k) for k in ROLE_KEYS[:4] if k in r}
    if "feet" in r:
        roles["feet"] = list(r.names("feet"))
    return pairs, roles


def pair(
    pred: Sequence, gt: Sequence, joint_map: dict[str, str] | None
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """(pred, gt, gt_names) with matching columns; pred resampled to the GT frame rate."""
    if joint_map is None:
        common = [n for n in gt.names if n in pred.names]
        joint_map = {n: n for n in common}
    missing_p = [p for p in joint_map if p not in pred.names]
    missing_g = [g for g in joint_map.values() if g not in gt.names]
    if missing_p:
        raise InputError(pred.source, "joint_names", f"joints not in the prediction: {missing_p[:8]}")
    if missing_g:
        raise InputError(gt.source, "joint_names", f"joints not in the ground truth: {missing_g[:8]}")
    if len(joint_map) < 3:
        raise InputError(
            gt.source,
            "joint_names",
            f"only {len(joint_map)} joints in common with {pred.source}; pass --joints MAP.toml",
        )
    p = pred.pos_w[:, [pred.names.index(n) for n in joint_map]]
    g = gt.pos_w[:, [gt.names.index(n) for n in joint_map.values()]]
    if pred.fps != gt.fps:
        p = lerp_frames(p, pred.fps, sample_times(len(p), pred.fps, gt.fps))
    n = min(len(p), len(g))
    return p[:n], g[:n], tuple(joint_map.values())


def joint_set(names: tuple[str, ...], roles: dict[str, object], source: str) -> JointSet:
    def find(role: str) -> int:
        if role in roles:
            name = str(roles[role])
            if name not in names:
                raise InputError(source, f"roles.{role}", f"'{name}' is not among the compared joints")
            return names.index(name)
        for cand in ROLE_CANDIDATES[role]:
            if cand in names:
                return names.index(cand)
        raise InputError(
            source, f"roles.{role}", f"no {role} joint among {list(names)[:10]}...; name it in --joints MAP [roles]"
        )

    feet = roles.get("feet")
    missing = [f for f in feet or () if f not in names]
    if missing:
        raise InputError(source, "roles.feet", f"{missing} are not among the compared joints")
    foot_idx = tuple(names.index(f) for f in feet) if feet else (find("left_foot"), find("right_foot"))
    return JointSet(find("left_hip"), find("right_hip"), foot_idx)


def _check_frames(g: np.ndarray, pred: Sequence, gt: Sequence) -> None:
    if len(g) < MIN_FRAMES:
        raise InputError(
            gt.source,
            "frames",
            f"only {len(g)} frame(s) overlap with {pred.source}; the metrics need at least {MIN_FRAMES} (jitter is a "
            "third difference)",
        )


def evaluate(
    pred: Sequence, gt: Sequence, joint_map=None, roles=None, options=MetricOptions(), max_lag_s: float = 0.0
) -> dict:
    p, g, names = pair(pred, gt, joint_map)
    _check_frames(g, pred, gt)
    lag = 0
    if max_lag_s > 0:
        lag = estimate_lag_frames(p, g, int(round(max_lag_s * gt.fps)))
        p, g = apply_lag(p, g, lag)
        _check_frames(g, pred, gt)
    result = compute_metrics(p, g, gt.fps, joint_set(names, roles or {}, gt.source), options)
    result["summary"]["lag_frames"] = lag
    result["summary"]["lag_s"] = lag / gt.fps
    result["summary"]["frames"] = len(g)
    result["summary"]["joints"] = len(names)
    return result


def format_table(summary: dict) -> str:
    rows = [
        ("MPJPE", summary["mpjpe_mm"], "mm"),
        ("PA-MPJPE", summary["pa_mpjpe_mm"], "mm"),
        ("W-MPJPE", summary["w_mpjpe_mm"], "mm"),
        ("WA-MPJPE", summary["wa_mpjpe_mm"], "mm"),
        ("RTE", summary["rte_percent"], "%"),
        ("jitter", summary["jitter_m_s3"], "m/s^3"),
        ("foot skating", summary["foot_skating_mm"], "mm/frame"),
        ("lag", summary["lag_s"], "s"),
    ]
    return "\n".join(f"{name:14s}{value:12.3f} {unit}" for name, value, unit in rows)


def write_outputs(result: dict, out_json: Path) -> list[Path]:
    """``out_json``, ``<stem>.segments.csv`` and ``<stem>.png`` beside it."""
    plt = pyplot()

    csv_path, png = out_json.with_suffix(".segments.csv"), out_json.with_suffix(".png")
    with atomic_paths(out_json, csv_path, png) as (json_tmp, csv_tmp, png_tmp):
        write_json(json_tmp, {"summary": result["summary"], "segments": result["segments"]})
        write_csv(csv_tmp, ["start", "stop", "w_mpjpe_mm", "wa_mpjpe_mm"], result["segments"])
        _plot(plt, result, png_tmp)
    return [out_json, csv_path, png]


def _plot(plt, result: dict, png: Path) -> None:
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for key, series in result["per_frame_mm"].items():
        ax.plot(series, label=key.replace("_", "-").upper(), lw=1)
    ax.set_xlabel("frame")
    ax.set_ylabel("error (mm)")
    ax.legend()
    ax.grid(alpha=0.3)
    save_figure(fig, png)


def robot_vs_human(pred: Sequence, gt: Sequence, skeleton: str, pred_path: Path, gt_path: Path):
    """A G1 motion against the human it came from: bodies paired by the skeleton map, and the human
    moved into the robot's world by the motion's own transform (the scaled human)."""

    robot_side = [s for s, path in ((pred, pred_path), (gt, gt_path)) if "pelvis" in s.names and path.suffix == ".npz"]
    if len(robot_side) != 1:
        return pred, gt, None, {}
    smap = load_skeleton_map(skeleton)
    robot = robot_side[0]
    human = gt if robot is pred else pred
    robot_path = pred_path if robot is pred else gt_path
    transform = read_npz(robot_path).terrain_transform_w
    if "terrain_transform_w" not in (npz_keys(robot_path) or set()):
        print(
            f"egohtr-rl metrics: warning: {robot_path} has no terrain_transform_w: the human is compared unscaled "
            "(identity assumed), so errors include the human-to-robot scale",
            file=sys.stderr,
        )
    bodies = [b for b in smap.bodies if b.robot in robot.names]
    pos = np.stack([mean_joint(human.pos_w, human.names, b.human) for b in bodies], axis=1)
    scaled = Sequence(
        tuple(b.robot for b in bodies), apply_transform(pos, transform), human.fps, human.source + " (scaled)"
    )
    roles = {
        "left_hip": "left_hip_roll_link",
        "right_hip": "right_hip_roll_link",
        "feet": ["left_ankle_roll_link", "right_ankle_roll_link"],
    }
    joint_map = {b.robot: b.robot for b in bodies}
    return (robot, scaled, joint_map, roles) if robot is pred else (scaled, robot, joint_map, roles)
