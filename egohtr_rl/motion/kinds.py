"""What kind of motion file a path holds, so a wrong file gets a message naming the right command."""

from __future__ import annotations

from pathlib import Path

from egohtr_rl.readers import NPY_MAGIC, ZIP_MAGIC, head, npz_keys

SMPLX_KEYS = {"poses", "pose_body", "mocap_frame_rate", "mocap_framerate"}
HUMAN_KINDS = ("bvh", "joint_positions", "smplx")
DESCRIPTIONS = {
    "bvh": "a BVH file (human motion)",
    "joint_positions": "a NumPy array (human joint positions)",
    "smplx": "an SMPL-X npz (human motion)",
    "robot_npz": "a G1 motion npz",
    "npz": "an npz archive of unknown contents",
    "unknown": "not a motion file this tool reads",
}


def file_kind(path: str | Path) -> str:
    """One of ``DESCRIPTIONS``' keys, from the file's first bytes (and an npz's array names)."""
    start = head(path, 16)
    return kind_of(start, npz_keys(path) if start.startswith(ZIP_MAGIC) else None)


def kind_of(start: bytes, keys: set[str] | None) -> str:
    """One of ``DESCRIPTIONS``' keys from a file's first bytes and, for an npz, its array names."""
    if start.lstrip().startswith(b"HIERARCHY"):
        return "bvh"
    if start.startswith(NPY_MAGIC):
        return "joint_positions"
    if keys is None:
        return "unknown"
    if {"joint_pos", "body_pos_w"} <= keys:
        return "robot_npz"
    return "smplx" if keys & SMPLX_KEYS else "npz"


def not_robot_motion(path: str | Path, kind: str, command: str) -> str:
    """The problem text for a non-G1 file given to ``command`` (which takes a G1 motion npz)."""
    text = f"this is {DESCRIPTIONS[kind]}, but `{command}` takes a G1 motion npz"
    if kind in HUMAN_KINDS:
        text += f"; retarget it first: egohtr-rl retarget {path} --out OUT.npz"
    return text


ROBOT_MOTION_FOR_RETARGET = (
    "this is a G1 motion npz (already retargeted), but `retarget` takes human motion (.bvh, .npy joint positions, "
    "SMPL-X .npz); give this file to `view`, `scene --motion` or `metrics`"
)
