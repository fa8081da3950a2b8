"""Offscreen MP4 of the G1 playing a RobotMotion on its terrain (MuJoCo renderer, EGL by default)."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np
import trimesh
from tqdm import tqdm

from egohtr_rl.atomic import atomic_path
from egohtr_rl.errors import InputError
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import posed_frames, qpos_from_motion
from egohtr_rl.scene.convex import convex_pieces
from egohtr_rl.scene.mjcf import add_terrain

# What each MUJOCO_GL backend needs, for the message when it cannot start.
RENDERER_NEEDS = {
    "egl": "libEGL with a GPU driver or Mesa (apt install libegl1 libgl1)",
    "osmesa": "the OSMesa software renderer (apt install libosmesa6)",
    "glfw": "GLFW and a display (pip install glfw; DISPLAY set)",
}


VIDEO_NEEDS = (
    "video needs MuJoCo's offscreen renderer: EGL (apt install libegl1 libgl1, then MUJOCO_GL=egl) or OSMesa "
    "(apt install libosmesa6, then MUJOCO_GL=osmesa); `egohtr-rl view` shows the same in a browser without either"
)


def check_renderer() -> None:
    """Start MuJoCo's offscreen renderer on a one-geom model; an ``InputError`` naming the backend
    (``$MUJOCO_GL``) and what it needs if it cannot start. Call before any long work."""

    backend = (os.environ.get("MUJOCO_GL") or "glfw").lower()
    if backend == "disable":
        raise InputError("MUJOCO_GL=disable", None, f"rendering is switched off; {VIDEO_NEEDS}")
    try:
        model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=".1"/></worldbody></mujoco>')
        with mujoco.Renderer(model, 16, 16):
            pass
    except Exception as err:  # OpenGL, mujoco and ctypes raise their own types
        needs = RENDERER_NEEDS.get(backend, "one of MUJOCO_GL=egl, osmesa or glfw")
        detail = (str(err).strip().splitlines() or [type(err).__name__])[0][:160]
        raise InputError(
            f"MUJOCO_GL={backend}",
            None,
            f"the offscreen renderer cannot start ({detail}); it needs {needs}; {VIDEO_NEEDS}",
        ) from None


def _scene_model(terrain_mesh_w: trimesh.Trimesh | None):
    spec = g1.base_spec()
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
    hulls = [] if terrain_mesh_w is None else convex_pieces(terrain_mesh_w)
    add_terrain(spec, hulls, floor_z_m=0.0)
    spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    return spec.compile(), mujoco


def render_video(
    motion: RobotMotion,
    out_path: str | Path,
    terrain_mesh_w: trimesh.Trimesh | None = None,
    width: int = 480,
    height: int = 360,
    video_fps: float = 25.0,
    progress: bool = True,
) -> Path:
    """Writes ``out_path`` (MP4 at ``video_fps`` or the motion's fps if lower), camera following the pelvis.

    Shadows and reflections are off: software EGL renders ~4x faster without them.
    """

    model, _ = _scene_model(terrain_mesh_w)
    return render_qpos(model, qpos_from_motion(motion, model), motion.fps, out_path, width, height, video_fps, progress)


def render_qpos(
    model,
    qpos: np.ndarray,
    fps: float,
    out_path: str | Path,
    width: int = 480,
    height: int = 360,
    video_fps: float = 25.0,
    progress: bool = True,
) -> Path:
    """MP4 of a qpos trajectory of ``model`` (e.g. a policy rollout), camera following the root."""

    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    camera = mujoco.MjvCamera()
    camera.distance, camera.elevation, camera.azimuth = 3.0, -20.0, 135.0
    stride = max(1, int(round(fps / video_fps)))
    # The encoder is an ffmpeg subprocess (fork, then exec at once): JAX's at-fork warning about
    # deadlocks in forked multithreaded children does not apply to it.
    quiet_fork = warnings.catch_warnings()
    with quiet_fork, mujoco.Renderer(model, height, width) as renderer, atomic_path(out_path) as tmp:
        warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
        writer = imageio.get_writer(tmp, format="FFMPEG", fps=fps / stride, codec="libx264", macro_block_size=8)
        root_adr = model.joint(g1.ROOT_JOINT).qposadr[0]
        shown = np.asarray(qpos)[::stride]
        for data in tqdm(
            posed_frames(model, shown),
            total=len(shown),
            desc="render",
            unit="frame",
            disable=None if progress else True,
            leave=False,
        ):
            camera.lookat[:] = data.qpos[root_adr : root_adr + 3] * [1, 1, 0] + [0, 0, 0.6]
            renderer.update_scene(data, camera)
            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
                renderer.scene.flags[flag] = False
            writer.append_data(renderer.render())
        writer.close()
    return Path(out_path)
