"""egohtr-rl: human motion on rough terrain -> Unitree G1 reference motions, terrain and policies."""

import ctypes.util as _ctypes_util
import os as _os

# Offscreen rendering on headless machines: MuJoCo reads MUJOCO_GL when it is first imported.
# Only ask for EGL where the library exists (a GPU training box may have none).
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY") and _ctypes_util.find_library("EGL"):
    _os.environ["MUJOCO_GL"] = "egl"

__version__ = "0.1.0"
