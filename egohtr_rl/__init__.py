"""egohtr-rl: human motion on rough terrain -> Unitree G1 reference motions, terrain and policies."""

import os as _os

# Offscreen rendering on headless machines: MuJoCo reads MUJOCO_GL when it is first imported.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

__version__ = "0.1.0"
