"""The hardware variant's PD gain scaling, one function for every physics implementation.

The model's position actuators apply ``Kp (ctrl - q) - Kd qdot``. Scaled gains ``s_p Kp`` and
``s_d Kd`` are exactly the actuator at ``ctrl = q + s_p (target - q)`` plus the joint torque
``-(s_d - 1) Kd qdot``; both are recomputed from the current joint state at every physics substep.
Written against the array API that NumPy and ``jax.numpy`` share, so the MJX path (traced) and the
native C path (NumPy, per substep) compute the same numbers.
"""

from __future__ import annotations


def pd_command(joint_pos, joint_vel, target, kp_scale, kd_scale, kd):
    """(actuator ``ctrl``, extra joint torque in N m) for position targets under scaled gains."""
    ctrl = joint_pos + kp_scale * (target - joint_pos)
    torque = -(kd_scale - 1.0) * kd * joint_vel
    return ctrl, torque
