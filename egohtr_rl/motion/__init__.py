"""Motion data: the HumanMotion / RobotMotion types, loaders, writers and resampling."""

from egohtr_rl.motion.types import HumanMotion, RobotMotion

__all__ = ["HumanMotion", "RobotMotion"]
