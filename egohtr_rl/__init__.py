"""egohtr-rl: human motion on rough terrain -> Unitree G1 reference motions, terrain and policies."""

import ctypes.util as _ctypes_util
import os as _os

# Offscreen rendering on headless machines: MuJoCo reads MUJOCO_GL when it is first imported.
# Only ask for EGL where the library exists (a GPU training box may have none).
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY") and _ctypes_util.find_library("EGL"):
    _os.environ["MUJOCO_GL"] = "egl"

__version__ = "0.1.0"

# mujoco.mjx prints "Failed to import warp ..." on stdout when the optional warp-lang is absent: importing
# this library prints nothing (egohtr_rl/quiet.py; asking for the Warp physics still says how to install it).
from egohtr_rl.quiet import quiet_third_party as _quiet_third_party  # noqa: E402

_quiet_third_party()
