"""Human motion (BVH, joint positions, SMPL-X: loading, units, resampling, contact labels) and the shared
HumanMotion / RobotMotion types. G1 motion files are ``egohtr_rl.g1motion``, above ``robot`` and ``scene``."""

from egohtr_rl.motion.types import HumanMotion, RobotMotion

__all__ = ["HumanMotion", "RobotMotion"]
