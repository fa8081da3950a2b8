"""MP4 rendering: frame count follows the stride, frames show the robot and follow its motion."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import motion_from_qpos

imageio = pytest.importorskip("imageio.v2")


def _frames(path):
    reader = imageio.get_reader(path, format="FFMPEG")
    try:
        return reader.get_meta_data()["fps"], [reader.get_data(k) for k in range(reader.count_frames())]
    finally:
        reader.close()


def test_render_video_writes_strided_frames_of_the_moving_robot(tmp_path):
    from egohtr_rl.render import render_video

    model = g1.kinematic_model()
    root = model.joint(g1.ROOT_JOINT).qposadr[0]
    qpos = np.tile(model.qpos0, (12, 1))
    qpos[:, root + 2] = 0.8  # pelvis height (m)
    qpos[:, root + 1] = np.linspace(0.0, 0.6, 12)  # sideways walk (y, m): the robot moves across the following camera
    motion = motion_from_qpos(qpos, fps=30.0, model=model)
    box = trimesh.creation.box(extents=[0.4, 0.4, 0.2])
    box.apply_translation([0.6, 0.0, 0.1])
    out = tmp_path / "clip.mp4"
    try:
        written = render_video(motion, out, terrain_mesh_w=box, width=96, height=64, video_fps=15.0, progress=False)
    except Exception as err:  # no offscreen GL on this machine: nothing to test here
        if "gl" in type(err).__name__.lower() or "context" in str(err).lower():
            pytest.skip(f"no offscreen OpenGL: {err}")
        raise
    assert written == out and not list(tmp_path.glob("*.tmp*"))
    fps, frames = _frames(out)
    assert fps == pytest.approx(15.0)
    assert len(frames) == 6  # 12 frames at 30 fps, every 2nd kept
    assert frames[0].shape == (64, 96, 3)
    assert all(f.std() > 3.0 for f in frames)  # not a blank image
    # The camera follows the pelvis, the box stays put: the first and last frames differ.
    assert np.abs(frames[0].astype(float) - frames[-1].astype(float)).mean() > 0.5


def test_encoding_beside_jax_threads_gives_no_fork_warning(tmp_path):
    """`play --video` renders after JAX has started its threads; the ffmpeg subprocess (fork + exec)
    must not bring JAX's at-fork deadlock warning with it."""
    import warnings

    import jax

    from egohtr_rl.render import render_qpos

    jax.devices()  # the backend, and with it JAX's at-fork hook
    model = g1.kinematic_model()
    qpos = np.tile(model.qpos0, (4, 1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            render_qpos(model, qpos, 30.0, tmp_path / "v.mp4", 64, 48, 30.0, progress=False)
        except Exception as err:  # no offscreen GL on this machine: nothing to test here
            if "gl" in type(err).__name__.lower() or "context" in str(err).lower():
                pytest.skip(f"no offscreen OpenGL: {err}")
            raise
    assert not [w for w in caught if "fork" in str(w.message)], [str(w.message) for w in caught]
    assert (tmp_path / "v.mp4").stat().st_size > 0
