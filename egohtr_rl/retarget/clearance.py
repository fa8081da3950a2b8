"""A mink limit that keeps robot geoms clear of terrain geoms and pushes them out of penetration.

Constraint per geom pair within ``detection_distance_m``: n^T (J2 - J1) dq <= gain * (d - d_min),
on the QP's displacement dq. Unlike a pure velocity damper, a pair closer than d_min (or
interpenetrating, d < 0) gets a negative bound, so the step must separate it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from egohtr_rl.retarget._mink import mink

compute_contact_normal_jacobian = mink.limits.collision_avoidance_limit.compute_contact_normal_jacobian
Constraint, Limit = mink.Constraint, mink.Limit


class TerrainClearanceLimit(Limit):
    def __init__(
        self,
        model: mujoco.MjModel,
        robot_geoms: list[str],
        terrain_geoms: list[str],
        gain: float = 0.6,
        min_distance_m: float = 0.005,
        detection_distance_m: float = 0.1,
    ):
        self.model = model
        self.pairs = [(model.geom(a).id, model.geom(b).id) for a in robot_geoms for b in terrain_geoms]
        self.gain = gain
        self.min_distance_m = min_distance_m
        self.detection_distance_m = detection_distance_m
        self._fromto = np.zeros(6)
        self._normal = np.zeros(3)
        self._jac1 = np.zeros((3, model.nv))
        self._jac2 = np.zeros((3, model.nv))

    def distances_m(self, data: mujoco.MjData) -> np.ndarray:
        return np.array(
            [
                mujoco.mj_geomDistance(self.model, data, a, b, self.detection_distance_m, self._fromto)
                for a, b in self.pairs
            ]
        )

    def compute_qp_inequalities(self, configuration, dt: float) -> Constraint:
        del dt  # the bound is on the displacement itself
        data = configuration.data
        rows, bounds = [], []
        for a, b in self.pairs:
            dist = mujoco.mj_geomDistance(self.model, data, a, b, self.detection_distance_m, self._fromto)
            if dist >= self.detection_distance_m:
                continue
            row = compute_contact_normal_jacobian(
                self.model, data, a, b, self._fromto, self._normal, self._jac1, self._jac2
            )
            # fromto points from geom a to geom b; when they interpenetrate the direction flips
            sign = -1.0 if dist >= 0 else 1.0
            rows.append(sign * row)
            bounds.append(self.gain * (dist - self.min_distance_m))
        if not rows:
            return Constraint()
        return Constraint(G=np.array(rows), h=np.array(bounds))
