"""Per-frame, warm-started mink IK over body-pose targets, with joint, velocity and terrain limits."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from tqdm import tqdm

from egohtr_rl.retarget._mink import mink
from egohtr_rl.retarget.clearance import TerrainClearanceLimit
from egohtr_rl.robot import g1

ROBOT_COLLISION_BIT = 2  # IK-only collision flags: robot geoms collide with terrain geoms, nothing else


@dataclass(frozen=True)
class IkOptions:
    iterations_per_frame: int = 2
    init_iterations: int = 150
    posture_cost: float = 0.02
    damping: float = 1e-3
    max_joint_speed_rad_s: float = 25.0
    min_terrain_distance_m: float = 0.001
    terrain_detection_distance_m: float = 0.1
    collision_gain: float = 0.6
    max_penetration_m: float = 0.002  # deeper after a frame's iterations: iterate more
    max_extra_iterations: int = 20
    solver: str = "daqp"


@dataclass(frozen=True)
class BodyTargets:
    """Per-frame world-frame pose targets for a set of robot bodies."""

    bodies: tuple[str, ...]
    pos_w: np.ndarray  # (T, N, 3)
    rot_w: np.ndarray  # (T, N, 3, 3)
    pos_weight: np.ndarray  # (N,)
    rot_weight: np.ndarray  # (N,)


def ik_model(spec: mujoco.MjSpec, robot_geoms: tuple[str, ...], terrain_geoms: list[str]) -> mujoco.MjModel:
    """Compile ``spec`` with collision flags that let mink's collision limit pair robot and terrain geoms."""
    for name in robot_geoms:
        geom = spec.geom(name)
        geom.contype, geom.conaffinity = ROBOT_COLLISION_BIT, 0
    for name in terrain_geoms:
        geom = spec.geom(name)
        geom.contype, geom.conaffinity = 0, ROBOT_COLLISION_BIT
    return spec.compile()


class Solver:
    """Holds the mink configuration, tasks and limits for one model; ``solve`` runs a whole clip."""

    def __init__(
        self,
        model: mujoco.MjModel,
        targets: BodyTargets,
        robot_geoms: tuple[str, ...],
        terrain_geoms: list[str],
        options: IkOptions,
        fps: float,
    ):
        self.model = model
        self.options = options
        self.dt_s = 1.0 / fps
        self.targets = targets
        self.configuration = mink.Configuration(model)
        self.frame_tasks = [
            mink.FrameTask(b, "body", position_cost=float(wp), orientation_cost=float(wr), lm_damping=1.0)
            for b, wp, wr in zip(targets.bodies, targets.pos_weight, targets.rot_weight)
        ]
        self.posture = mink.PostureTask(model, cost=options.posture_cost)
        self.posture.set_target(g1.default_qpos(model))
        joints = g1.actuated_joint_names(model)
        self.limits_init: list[mink.Limit] = [mink.ConfigurationLimit(model)]
        self.collision: TerrainClearanceLimit | None = None
        if terrain_geoms:
            self.collision = TerrainClearanceLimit(
                model,
                list(robot_geoms),
                list(terrain_geoms),
                gain=options.collision_gain,
                min_distance_m=options.min_terrain_distance_m,
                detection_distance_m=options.terrain_detection_distance_m,
            )
            self.limits_init.append(self.collision)
        self.limits = self.limits_init + [mink.VelocityLimit(model, {j: options.max_joint_speed_rad_s for j in joints})]
        self.tasks = [*self.frame_tasks, self.posture]

    def _set_targets(self, t: int) -> None:
        for i, task in enumerate(self.frame_tasks):
            rot = mink.SO3.from_matrix(self.targets.rot_w[t, i])
            task.set_target(mink.SE3.from_rotation_and_translation(rot, self.targets.pos_w[t, i]))

    def _iterate(self, n: int, dt_s: float, limits: list) -> None:
        for _ in range(n):
            vel = mink.solve_ik(
                self.configuration, self.tasks, dt_s, self.options.solver, damping=self.options.damping, limits=limits
            )
            self.configuration.integrate_inplace(vel, dt_s)

    def penetration_m(self) -> float:
        """Deepest robot-terrain penetration of the current configuration (0 if none)."""
        if self.collision is None:
            return 0.0
        return max(0.0, -float(self.collision.distances_m(self.configuration.data).min()))

    def initial_qpos(self) -> np.ndarray:
        """Default pose placed at the first pelvis target (pelvis must be among the targets if given)."""
        q = g1.default_qpos(self.model)
        if g1.ROOT_BODY in self.targets.bodies:
            i = self.targets.bodies.index(g1.ROOT_BODY)
            adr = self.model.joint(g1.ROOT_JOINT).qposadr[0]
            q[adr : adr + 3] = self.targets.pos_w[0, i]
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, self.targets.rot_w[0, i].ravel())
            q[adr + 3 : adr + 7] = quat
        return q

    def solve(self, progress: bool = True) -> np.ndarray:
        """(T, nq) joint trajectory; the first frame converges from the default pose without velocity limits."""
        n = self.targets.pos_w.shape[0]
        out = np.zeros((n, self.model.nq))
        self.configuration.update(self.initial_qpos())
        self._set_targets(0)
        self._iterate(self.options.init_iterations, self.dt_s, self.limits_init)
        k = self.options.iterations_per_frame
        for t in tqdm(range(n), desc="retarget", unit="frame", disable=None if progress else True, leave=False):
            if t > 0:
                self._set_targets(t)
                self._iterate(k, self.dt_s / k, self.limits)
                # a fast approach can overshoot the linearised collision bound: settle it here
                extra = 0
                while (
                    extra < self.options.max_extra_iterations and self.penetration_m() > self.options.max_penetration_m
                ):
                    self._iterate(1, self.dt_s / k, self.limits_init)
                    extra += 1
            out[t] = self.configuration.q
        return out
