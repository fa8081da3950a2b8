"""SMPL-X parameter sequences (AMASS / EgoHTR npz) -> joint positions via the ``smplx`` package.

The SMPL-X model files are licensed: the user passes the directory (or file) they downloaded.
Joint world rotations come from chaining the pose's axis-angles along the model's kinematic tree.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egohtr_rl.errors import InputError
from egohtr_rl.motion.joint_positions import check_finite
from egohtr_rl.motion.rotations import quat_from_matrix, rotvec_to_matrix
from egohtr_rl.motion.types import HumanMotion
from egohtr_rl.readers import load_npz

NUM_JOINTS = 55  # body 22 + jaw + 2 eyes + 2 x 15 hand joints
FPS_KEYS = ("mocap_frame_rate", "mocap_framerate")


@dataclass(frozen=True)
class SmplxKeys:
    """Key names inside the npz; the defaults are AMASS's."""

    poses: str = "poses"  # (T, 165) axis-angles, or use root_orient + pose_body (+ pose_hand) below
    root_orient: str = "root_orient"
    pose_body: str = "pose_body"
    pose_hand: str = "pose_hand"
    trans: str = "trans"
    betas: str = "betas"
    gender: str = "gender"
    fps: tuple[str, ...] = FPS_KEYS


def _full_pose(data, keys: SmplxKeys, src: str) -> np.ndarray:
    if keys.poses in data:
        poses = np.asarray(data[keys.poses], dtype=np.float64)
        if poses.ndim != 2 or poses.shape[1] != NUM_JOINTS * 3:
            raise InputError(src, keys.poses, f"expected shape (T, {NUM_JOINTS * 3}), got {poses.shape}")
        return poses
    if keys.root_orient in data and keys.pose_body in data:
        root = np.asarray(data[keys.root_orient], dtype=np.float64)
        body = np.asarray(data[keys.pose_body], dtype=np.float64)
        t = root.shape[0]
        hands = np.asarray(data[keys.pose_hand], dtype=np.float64) if keys.pose_hand in data else np.zeros((t, 90))
        if root.shape != (t, 3) or body.shape != (t, 63) or hands.shape != (t, 90):
            raise InputError(
                src,
                keys.pose_body,
                f"expected root (T,3), body (T,63), hands (T,90); got {root.shape}, {body.shape}, {hands.shape}",
            )
        return np.hstack([root, body, np.zeros((t, 9)), hands])
    raise InputError(src, keys.poses, f"missing: expected '{keys.poses}' or '{keys.root_orient}' + '{keys.pose_body}'")


def load_smplx_npz(
    path: str | Path,
    model_path: str | Path | None,
    keys: SmplxKeys = SmplxKeys(),
    gender: str | None = None,
    fps: float | None = None,
    fill_nan: bool = False,
) -> HumanMotion:
    src = str(path)
    data = load_npz(path, "SMPL-X npz")
    poses = _full_pose(data, keys, src)
    t = poses.shape[0]
    poses = check_finite(poses[:, :, None], src, keys.poses, fill_nan)[:, :, 0]
    if keys.trans not in data:
        raise InputError(src, keys.trans, "missing (T, 3) root translation")
    trans = np.asarray(data[keys.trans], dtype=np.float64)
    if trans.shape != (t, 3):
        raise InputError(src, keys.trans, f"expected shape ({t}, 3), got {trans.shape}")
    trans = check_finite(trans[:, :, None], src, keys.trans, fill_nan)[:, :, 0]
    betas = np.asarray(data.get(keys.betas, np.zeros(10)), dtype=np.float64).reshape(-1)
    if fps is None:
        found = [k for k in keys.fps if k in data]
        if not found:
            raise InputError(src, keys.fps[0], f"missing frame rate (looked for {list(keys.fps)}); pass --fps")
        fps = float(np.asarray(data[found[0]]).reshape(-1)[0])
    gender = gender or (str(np.asarray(data[keys.gender]).reshape(-1)[0]) if keys.gender in data else "neutral")
    if model_path is None:
        raise InputError(src, "model_path", "SMPL-X input needs the SMPL-X model files: pass --smplx-model DIR")
    try:  # lazy: smplx and PyTorch are the optional [smplx] extra
        import smplx
        import torch
    except ImportError:
        raise InputError(
            src, "model_path", "SMPL-X input needs the smplx package: pip install 'egohtr-rl[smplx]'"
        ) from None
    model_path = Path(model_path)
    if not model_path.exists():
        raise InputError(model_path, "model_path", "SMPL-X model path not found")
    try:
        model = smplx.create(
            str(model_path),
            model_type="smplx",
            gender=gender,
            use_pca=False,
            flat_hand_mean=True,
            num_betas=len(betas),
            batch_size=t,
            use_face_contour=False,
        )
    except (OSError, AssertionError, KeyError, ValueError) as err:
        raise InputError(model_path, "model_path", f"cannot load the SMPL-X model: {err}") from None
    p = torch.as_tensor(poses, dtype=torch.float32)
    with torch.no_grad():
        out = model(
            global_orient=p[:, :3],
            body_pose=p[:, 3:66],
            jaw_pose=p[:, 66:69],
            leye_pose=p[:, 69:72],
            reye_pose=p[:, 72:75],
            left_hand_pose=p[:, 75:120],
            right_hand_pose=p[:, 120:165],
            transl=torch.as_tensor(trans, dtype=torch.float32),
            betas=torch.as_tensor(np.tile(betas, (t, 1)), dtype=torch.float32),
        )
    joints = out.joints[:, :NUM_JOINTS].numpy().astype(np.float64)
    parents = model.parents.numpy()
    rot_local = rotvec_to_matrix(poses.reshape(t, NUM_JOINTS, 3))
    rot_w = np.zeros_like(rot_local)
    for j in range(NUM_JOINTS):
        rot_w[:, j] = rot_local[:, j] if parents[j] < 0 else rot_w[:, parents[j]] @ rot_local[:, j]
    from smplx.joint_names import JOINT_NAMES  # lazy: the optional [smplx] extra

    return HumanMotion(
        fps=fps, joint_names=tuple(JOINT_NAMES[:NUM_JOINTS]), pos_w=joints, quat_w=quat_from_matrix(rot_w), source=src
    )
