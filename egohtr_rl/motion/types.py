"""The two motion types that cross stage boundaries. Units: metres, seconds, radians; world frame z-up."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from egohtr_rl.errors import InputError


@dataclass(frozen=True)
class HumanMotion:
    """A human joint trajectory in the world frame.

    pos_w: (T, J, 3) joint positions, metres, z-up.
    quat_w: optional (T, J, 4) joint world orientations, wxyz.
    """

    fps: float
    joint_names: tuple[str, ...]
    pos_w: np.ndarray
    quat_w: np.ndarray | None = None
    source: str = "<memory>"

    def __post_init__(self):
        pos = np.asarray(self.pos_w, dtype=np.float64)
        object.__setattr__(self, "pos_w", pos)
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InputError(self.source, "fps", f"expected a positive frame rate, got {self.fps}")
        if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] < 2:
            raise InputError(self.source, "pos_w", f"expected shape (T>=2, J, 3), got {pos.shape}")
        if pos.shape[1] != len(self.joint_names):
            raise InputError(
                self.source, "joint_names", f"{len(self.joint_names)} names for {pos.shape[1]} joints in the data"
            )
        if len(set(self.joint_names)) != len(self.joint_names):
            raise InputError(self.source, "joint_names", "joint names must be unique")
        if self.quat_w is not None:
            q = np.asarray(self.quat_w, dtype=np.float64)
            object.__setattr__(self, "quat_w", q)
            if q.shape != pos.shape[:2] + (4,):
                raise InputError(self.source, "quat_w", f"expected shape {pos.shape[:2] + (4,)}, got {q.shape}")

    @property
    def num_frames(self) -> int:
        return self.pos_w.shape[0]

    @property
    def duration_s(self) -> float:
        return (self.num_frames - 1) / self.fps

    def index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise InputError(
                self.source, "joint_names", f"joint '{name}' not found; have {list(self.joint_names)}"
            ) from None

    def joint(self, name: str) -> np.ndarray:
        """(T, 3) world positions of one joint."""
        return self.pos_w[:, self.index(name)]


@dataclass(frozen=True)
class RobotMotion:
    """A G1 reference motion: root pose, joint angles (MuJoCo order) and body states by forward kinematics.

    joint_pos: (T, 29) rad; body_pos_w (T, B, 3) m; body_quat_w (T, B, 4) wxyz;
    *_vel_w are world-frame velocities (m/s, rad/s); contact (T, 2) bool for (left, right) foot;
    terrain_transform_w (4, 4) maps the given terrain mesh into this motion's world.
    """

    fps: float
    joint_names: tuple[str, ...]
    body_names: tuple[str, ...]
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    body_pos_w: np.ndarray
    body_quat_w: np.ndarray
    body_lin_vel_w: np.ndarray
    body_ang_vel_w: np.ndarray
    contact: np.ndarray
    terrain_transform_w: np.ndarray = field(default_factory=lambda: np.eye(4))
    source: str = "<memory>"

    def __post_init__(self):
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "body_names", tuple(self.body_names))
        t = np.asarray(self.joint_pos).shape[0]
        nj, nb = len(self.joint_names), len(self.body_names)
        expected = {
            "joint_pos": (t, nj),
            "joint_vel": (t, nj),
            "body_pos_w": (t, nb, 3),
            "body_quat_w": (t, nb, 4),
            "body_lin_vel_w": (t, nb, 3),
            "body_ang_vel_w": (t, nb, 3),
            "contact": (t, 2),
            "terrain_transform_w": (4, 4),
        }
        for name, shape in expected.items():
            arr = np.asarray(getattr(self, name), dtype=bool if name == "contact" else np.float64)
            object.__setattr__(self, name, arr)
            if arr.shape != shape:
                raise InputError(self.source, name, f"expected shape {shape}, got {arr.shape}")
            if name != "contact" and not np.all(np.isfinite(arr)):
                bad = np.unique(np.argwhere(~np.isfinite(arr))[:, 0])[:5]
                raise InputError(self.source, name, f"non-finite values at frame(s) {bad.tolist()}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InputError(self.source, "fps", f"expected a positive frame rate, got {self.fps}")
        if "pelvis" not in self.body_names:
            raise InputError(self.source, "body_names", "expected a 'pelvis' body")

    @property
    def num_frames(self) -> int:
        return self.joint_pos.shape[0]

    def body_index(self, name: str) -> int:
        try:
            return self.body_names.index(name)
        except ValueError:
            raise InputError(self.source, "body_names", f"body '{name}' not found") from None

    def window(self, start_frame: int, end_frame: int) -> RobotMotion:
        """Frames ``start_frame`` to ``end_frame`` (both included) of the clip, as a clip of its own."""
        if not 0 <= start_frame < end_frame < self.num_frames:
            raise ValueError(f"window {start_frame}-{end_frame} is not inside frames 0-{self.num_frames - 1}")
        cut = slice(start_frame, end_frame + 1)
        per_frame = (
            "joint_pos",
            "joint_vel",
            "body_pos_w",
            "body_quat_w",
            "body_lin_vel_w",
            "body_ang_vel_w",
            "contact",
        )
        return replace(self, **{name: getattr(self, name)[cut] for name in per_frame})

    @property
    def root_pos_w(self) -> np.ndarray:
        return self.body_pos_w[:, self.body_index("pelvis")]

    @property
    def root_quat_w(self) -> np.ndarray:
        return self.body_quat_w[:, self.body_index("pelvis")]
