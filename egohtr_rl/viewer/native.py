"""MuJoCo's native viewer for desktop users: a policy rollout replayed in ``mujoco.viewer``."""

from __future__ import annotations

import os
import sys
import time

from egohtr_rl.errors import InputError

# GLFW key codes (mujoco.viewer passes them to key_callback)
KEY_SPACE, KEY_BACKSPACE = 32, 259


def check_display() -> None:
    """An ``InputError`` in one line when no window can open (no X11 or Wayland display)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise InputError(
            None,
            "--viewer",
            "no display (DISPLAY and WAYLAND_DISPLAY are unset): the native viewer needs a desktop session; "
            "use `egohtr-rl view POLICY --task T` (a browser) or `--video` instead",
        )


def replay(done) -> None:
    """Replays a ``sim2sim.PolicyRollout`` at its control rate until the window closes; space pauses,
    backspace restarts from the first frame."""
    # lazy: mujoco.viewer starts GLFW on import
    import mujoco.viewer

    model, qpos, dt = done.model, done.run.qpos, done.control_dt_s
    data = mujoco.MjData(model)
    state = {"paused": False, "frame": 0}

    def on_key(key: int) -> None:
        if key == KEY_SPACE:
            state["paused"] = not state["paused"]
        elif key == KEY_BACKSPACE:
            state["frame"] = 0

    with mujoco.viewer.launch_passive(model, data, key_callback=on_key) as viewer:
        while viewer.is_running():
            start = time.perf_counter()
            data.qpos[:] = qpos[state["frame"]]
            mujoco.mj_forward(model, data)
            viewer.sync()
            if not state["paused"]:
                state["frame"] = (state["frame"] + 1) % len(qpos)
            time.sleep(max(0.0, dt - (time.perf_counter() - start)))
