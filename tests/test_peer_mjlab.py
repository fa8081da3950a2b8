"""benchmarks/peers/mjlab.py: the clip in mjlab's motion format, and mjlab's log read back."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import REPO

spec = importlib.util.spec_from_file_location("peer_mjlab", REPO / "benchmarks" / "peers" / "mjlab.py")
mjlab = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mjlab)


def reference(fps=50.0, frames=4):
    """A BeyondMimic npz's arrays with its joints and bodies in reverse of mjlab's order, each value
    encoding (frame, index in mjlab's order) so that the reorder can be read back."""
    joints, bodies = list(reversed(mjlab.G1_JOINTS)), list(reversed(mjlab.G1_BODIES))
    t = np.arange(frames)[:, None]
    jv = 100 * t + np.array([mjlab.G1_JOINTS.index(n) for n in joints])[None]
    bv = 100 * t + np.array([mjlab.G1_BODIES.index(n) for n in bodies])[None]
    out = {"fps": np.array([fps]), "joint_names": np.array(joints), "body_names": np.array(bodies)}
    out |= {"joint_pos": jv, "joint_vel": -jv}
    for key, width in (("body_pos_w", 3), ("body_quat_w", 4), ("body_lin_vel_w", 3), ("body_ang_vel_w", 3)):
        out[key] = np.repeat(bv[..., None], width, axis=-1)
    return out


def test_the_motion_is_reordered_by_name_into_mjlabs_g1_order():
    out = mjlab.motion_arrays(reference(), "clip.npz")
    t = np.arange(4)[:, None]
    np.testing.assert_array_equal(out["joint_pos"], 100 * t + np.arange(29)[None])
    np.testing.assert_array_equal(out["joint_vel"], -(100 * t + np.arange(29)[None]))
    np.testing.assert_array_equal(out["body_quat_w"][..., 2], 100 * t + np.arange(30)[None])
    assert out["body_pos_w"].shape == (4, 30, 3) and out["body_quat_w"].shape == (4, 30, 4)
    assert out["joint_pos"].dtype == np.float32 and float(out["fps"][0]) == 50.0


def test_a_clip_mjlab_cannot_read_is_a_clear_error():
    with pytest.raises(mjlab.PeerError, match=r"clip.npz: fps: .* expected 50, got 30"):
        mjlab.motion_arrays(reference(fps=30.0), "clip.npz")
    ref = reference()
    ref["body_names"] = np.array([n if n != "torso_link" else "chest" for n in ref["body_names"]])
    with pytest.raises(mjlab.PeerError, match=r"clip.npz: body_names: mjlab's G1 needs torso_link"):
        mjlab.motion_arrays(ref, "clip.npz")
    ref = reference()
    del ref["joint_vel"]
    with pytest.raises(mjlab.PeerError, match=r"clip.npz: joint_vel: missing"):
        mjlab.motion_arrays(ref, "clip.npz")


def test_the_flat_clip_is_written_as_the_env_tracks_it(tmp_path):
    """The shipped flat clip, through the CLI: the same frames as the task's reference, by name."""
    out = tmp_path / "motion.npz"
    task = REPO / "tasks" / "flat_cmu_01_01.toml"
    done = subprocess.run(
        [sys.executable, str(REPO / "benchmarks/peers/mjlab.py"), "motion", str(task), str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    with np.load(REPO / "assets" / "demo" / "flat_cmu_01_01_g1.npz") as src, np.load(out) as got:
        j = [list(src["joint_names"]).index(n) for n in mjlab.G1_JOINTS]
        b = [list(src["body_names"]).index(n) for n in mjlab.G1_BODIES]
        np.testing.assert_allclose(got["joint_pos"], src["joint_pos"][:, j], rtol=1e-6)
        np.testing.assert_allclose(got["body_pos_w"], src["body_pos_w"][:, b], rtol=1e-6)
        assert set(got.files) == {"fps", *mjlab.MOTION_ARRAYS}
    missing = subprocess.run(
        [sys.executable, str(REPO / "benchmarks/peers/mjlab.py"), "motion", str(tmp_path / "no.toml"), str(out)],
        capture_output=True,
        text=True,
    )
    assert missing.returncode == 2 and "Traceback" not in missing.stderr and "no.toml" in missing.stderr


# two iterations as rsl_rl 5.4.2 prints them (rsl_rl/utils/logger.py), colour codes included
LOG = """\
[INFO] Training with: device=cuda:0, seed=0, rank=0
################################################################################
\x1b[1m                        Learning iteration 0/1000                        \x1b[0m

                       Total steps: 98304
                  Steps per second: 45123
                   Collection time: 1.812s
                     Learning time: 0.367s
               Mean value_function loss: 0.0421
                       Mean reward: 0.53
               Mean episode length: 12.40
                   Mean action std: 1.00
      Metrics/motion/error_body_pos: 0.2113
--------------------------------------------------------------------------------
                    Iteration time: 2.18s
                      Time elapsed: 0:00:02
                               ETA: 0:36:20
################################################################################
\x1b[1m                        Learning iteration 1/1000                        \x1b[0m

                       Total steps: 196608
                  Steps per second: 250871
                   Collection time: 0.301s
                     Learning time: 0.091s
                       Mean reward: 0.61
               Mean episode length: 14.02
--------------------------------------------------------------------------------
                    Iteration time: 0.39s
                      Time elapsed: 1 day, 1:02:03
"""


def test_mjlabs_log_is_read_per_iteration():
    rows = mjlab.parse_log(LOG)
    assert [r["iteration"] for r in rows] == [0, 1] and rows[0]["iterations"] == 1000
    assert rows[0]["env_steps"] == 98304 and rows[0]["steps_per_s"] == 45123
    assert rows[0]["collection_s"] == pytest.approx(1.812) and rows[0]["learning_s"] == pytest.approx(0.367)
    assert rows[0]["Metrics/motion/error_body_pos"] == pytest.approx(0.2113)
    assert rows[0]["elapsed_s"] == 2 and rows[1]["elapsed_s"] == 86400 + 3600 + 2 * 60 + 3
    assert rows[1]["mean_episode_length"] == pytest.approx(14.02) and "Metrics/motion/error_body_pos" not in rows[1]


def _mjlab_sources() -> dict[str, str]:
    """mjlab's own source files that declare what train_command sets, read from its wheel."""
    import zipfile

    from tests.test_peer_mjlab_eval import mjlab_wheel

    names = ("rl/config.py", "scene/scene.py", "tasks/tracking/mdp/commands.py", "scripts/train.py")
    with zipfile.ZipFile(mjlab_wheel()) as zf:
        return {n: zf.read(f"mjlab/{n}").decode() for n in names}


def test_the_train_command_sets_fields_that_mjlab_declares(tmp_path):
    """Each option of mjlab's training command is a field of mjlab 1.6.0's own config dataclasses, as
    tyro spells it (underscores as hyphens): a misspelt one would stop the run on the GPU machine."""
    cmd = mjlab.train_command(tmp_path, tmp_path / "m.npz", 4096, 10, 3, tmp_path / "logs", save_interval=2)
    assert cmd[1:4] == ["-m", "mjlab.scripts.train", mjlab.TASK_ID]
    assert "--agent.save-interval=2" in cmd and "--agent.max-iterations=10" in cmd
    assert not any("save-interval" in a for a in mjlab.train_command(tmp_path, tmp_path, 1, 1, 0, tmp_path))
    sources = _mjlab_sources()
    where = {
        "agent": "rl/config.py",
        "env.scene": "scene/scene.py",
        "env.commands.motion": "tasks/tracking/mdp/commands.py",
        "": "scripts/train.py",
    }
    for option in cmd[4:]:
        key = option.split("=", 1)[0].removeprefix("--")
        section, _, field = key.rpartition(".")
        text = sources[where[section]]
        assert f"  {field.replace('-', '_')}:" in text, f"{option}: no field {field} in mjlab/{where[section]}"


def test_mjlabs_process_finds_an_ffmpeg_where_pack_stripped_the_bundled_one(tmp_path):
    """imageio-ffmpeg copied into a site without its binaries, as `pack` leaves it (STRIP), with no
    ffmpeg on the PATH: asking it for its exe (what `import mjlab` does) fails in the plain environment
    and succeeds in the one `train` gives mjlab."""
    import shutil

    import imageio_ffmpeg

    site = tmp_path / "site"
    shutil.copytree(Path(imageio_ffmpeg.__file__).parent, site / "imageio_ffmpeg")
    for binary in (site / "imageio_ffmpeg" / "binaries").glob("ffmpeg-*"):
        binary.unlink()
    probe = [sys.executable, "-c", "import imageio_ffmpeg; print(imageio_ffmpeg.get_ffmpeg_exe())"]
    bare = {"PATH": str(tmp_path), "PYTHONPATH": str(site), "HOME": str(tmp_path)}
    plain = subprocess.run(probe, env=bare, capture_output=True, text=True)
    assert plain.returncode != 0 and "No ffmpeg exe could be found" in plain.stderr
    env = mjlab.train_environment(site, bare)
    assert env["PYTHONPATH"] == str(site) and env["MUJOCO_GL"] == "egl"
    given = subprocess.run(probe, env=env, capture_output=True, text=True)
    assert given.returncode == 0, given.stderr
    assert given.stdout.strip() == "/bin/false"
    named = mjlab.train_environment(site, dict(bare, IMAGEIO_FFMPEG_EXE="/opt/ffmpeg"))
    assert named["IMAGEIO_FFMPEG_EXE"] == "/opt/ffmpeg"
