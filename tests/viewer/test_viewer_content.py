"""What the viewer draws, checked without a browser: posed G1 parts against MuJoCo's own kinematics,
the height-scan points against the heightmap, a policy rollout beside its reference, and bad input."""

from __future__ import annotations

import socket

import mujoco
import numpy as np
import pytest

from egohtr_rl.cli import main
from egohtr_rl.viewer.content import from_motion_file, scan_points
from egohtr_rl.viewer.geometry import part_poses, retarget_qpos, robot_parts, visual_model
from tests.conftest import DEMO, REPO

FLAT_CLIP = DEMO / "flat_cmu_01_01_g1.npz"


@pytest.fixture(scope="module")
def flat():
    return from_motion_file(FLAT_CLIP)


def test_parts_are_the_robots_meshes_posed_as_mujoco_poses_them(flat):
    model = flat.model
    parts = robot_parts(model)
    assert len(parts) == sum(
        1 for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and model.geom_bodyid[g] > 0
    )
    assert sum(len(p.faces) for p in parts) < sum(model.mesh_facenum) / 4  # decimated for a software-WebGL browser
    t = 37
    pos, wxyz = part_poses(model, flat.qpos[t : t + 1], [p.geom_id for p in parts])
    data = mujoco.MjData(model)
    data.qpos[:] = flat.qpos[t]
    mujoco.mj_forward(model, data)
    for k, p in enumerate(parts):
        np.testing.assert_allclose(pos[0, k], data.geom_xpos[p.geom_id], atol=1e-9)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, wxyz[0, k])
        np.testing.assert_allclose(mat, data.geom_xmat[p.geom_id], atol=1e-9)
    assert flat.contact.shape == (flat.num_frames, 2) and flat.terrain == ()


def test_qpos_moves_between_models_by_joint_name(flat):
    model = flat.model
    names = [model.joint(j).name for j in range(model.njnt)]
    shuffled = mujoco.MjSpec()  # the same joints in another order
    body = shuffled.worldbody.add_body(name="root")
    body.add_freejoint(name=names[0])
    body.add_geom(size=[0.1, 0, 0])
    for name in reversed(names[1:]):  # a chain, one hinge per body
        body = body.add_body(name=f"b_{name}")
        body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE)
        body.add_geom(size=[0.05, 0, 0])
    other = shuffled.compile()
    there = retarget_qpos(flat.qpos[:3], model, other)
    back = retarget_qpos(there, other, model)
    np.testing.assert_allclose(back, flat.qpos[:3])
    assert there[0, other.joint(names[5]).qposadr[0]] == flat.qpos[0, model.joint(names[5]).qposadr[0]]


def test_scan_points_lie_on_the_heightmap_around_the_pelvis_along_its_heading():
    from egohtr_rl.scene.heightmap import Heightmap
    from egohtr_rl.scene.scan import ScanPattern

    model = visual_model()
    qpos = np.tile(model.qpos0, (2, 1))
    qpos[:, :3] = [[1.0, 2.0, 0.8], [1.5, 2.0, 0.8]]
    yaw = np.pi / 2  # facing +y in the second frame
    qpos[1, 3:7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
    x, y = np.meshgrid(np.arange(0, 4, 0.05), np.arange(0, 4, 0.05))
    heightmap = Heightmap(0.1 * x + 0.2 * y, np.array([0.0, 0.0]), 0.05)  # a plane: bilinear is exact
    pattern = ScanPattern((0.4, 0.2), 0.1)
    pts = scan_points(model, qpos, heightmap, pattern)
    assert pts.shape == (2, pattern.num_points, 3)
    np.testing.assert_allclose(pts[..., 2], 0.1 * pts[..., 0] + 0.2 * pts[..., 1], atol=1e-9)
    np.testing.assert_allclose(pts[0, :, :2].mean(0), [1.0, 2.0], atol=1e-9)  # centred on the pelvis
    # the grid's long side (0.4 m, the heading) runs along x at yaw 0 and along y at yaw 90 degrees
    extent0, extent1 = np.ptp(pts[0, :, :2], axis=0), np.ptp(pts[1, :, :2], axis=0)
    np.testing.assert_allclose(extent0, [0.4, 0.2], atol=1e-9)
    np.testing.assert_allclose(extent1, [0.2, 0.4], atol=1e-9)


def test_a_rollout_is_shown_beside_its_reference(zero_policy):
    from egohtr_rl.viewer.content import from_policy

    view = from_policy(zero_policy, REPO / "tasks" / "flat_cmu_01_01.toml")
    flat = from_motion_file(FLAT_CLIP)
    assert len(view.ghost_qpos) == flat.num_frames  # the whole reference, from the policy file
    np.testing.assert_allclose(view.ghost_qpos[:, :3], flat.qpos[:, :3], atol=1e-5)
    frames = view.num_frames
    assert view.series["body error (mm)"].shape == (frames,) and view.foot_force_n.shape == (frames, 2)
    assert view.series["body error (mm)"][0] == 0.0
    # zero actions hold the default pose: the walker falls behind its reference and the episode ends
    assert frames < flat.num_frames and view.end_frame == frames - 1 and "anchor height" in view.end_reason
    assert view.foot_force_n[1:5].sum() > 100.0  # standing on its feet at the start (G1 ~ 35 kg)
    assert len(view.terrain) == 0 or all(len(m.faces) for m in view.terrain)
    # each step's reward terms as the env weighs them (values at known states: tests/test_step_rewards.py)
    from egohtr_rl.envs.config import RewardConfig
    from egohtr_rl.robot import g1

    c = RewardConfig()
    terms = view.reward_terms
    assert list(terms) == [t for t in c.terms if getattr(c, t) != 0.0]
    assert all(v.shape == (frames,) and v[0] == 0.0 for v in terms.values())
    assert 0.9 * c.body_pos < terms["body_pos"][1] <= c.body_pos and terms["body_pos"][-1] < terms["body_pos"][1]
    np.testing.assert_array_equal(terms["action_rate"], 0.0)  # zero actions never change
    joints = g1.actuated_joint_names(view.model)
    q = view.qpos[:, [view.model.joint(n).qposadr[0] for n in joints]]
    lo, hi = np.array([view.model.jnt_range[view.model.joint(n).id] for n in joints]).T
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    over = np.maximum(mid - 0.9 * half - q, 0) + np.maximum(q - mid - 0.9 * half, 0)
    np.testing.assert_allclose(terms["joint_limit"][1:], c.joint_limit * over.sum(-1)[1:], rtol=1e-4, atol=1e-6)
    assert terms["joint_limit"].min() < 0.0  # falling, it bends past the soft limits


def test_a_motion_with_a_retarget_report_plots_its_penetration(tmp_path):
    import json
    import shutil

    from egohtr_rl.errors import InputError

    clip = tmp_path / "clip.npz"
    shutil.copy(FLAT_CLIP, clip)
    n = from_motion_file(clip).num_frames
    per_frame = [0.0] * n
    per_frame[40] = 3.5
    report = {"max_penetration_mm": 3.5, "max_penetration_frame": 40, "penetration_mm_per_frame": per_frame}
    clip.with_suffix(".report.json").write_text(json.dumps(report))
    view = from_motion_file(clip)
    assert view.series["penetration (mm)"][40] == 3.5 and view.series["penetration (mm)"].sum() == 3.5
    assert any("max penetration 3.5 mm at frame 40" in line for line in view.notes)
    clip.with_suffix(".report.json").write_text(json.dumps(report | {"penetration_mm_per_frame": per_frame[:-1]}))
    with pytest.raises(InputError, match=f"field 'penetration_mm_per_frame': expected {n} finite numbers"):
        from_motion_file(clip)


def test_a_frame_window_cuts_every_per_frame_array(flat):
    from egohtr_rl.errors import InputError
    from egohtr_rl.viewer.content import frame_window

    part = frame_window(flat, 100, 150)
    assert part.num_frames == 50 and part.first_frame == 100
    np.testing.assert_array_equal(part.qpos, flat.qpos[100:150])
    np.testing.assert_array_equal(part.contact, flat.contact[100:150])
    assert frame_window(flat, 490, None).num_frames == flat.num_frames - 490
    with pytest.raises(InputError, match="within the clip's 501 frames"):
        frame_window(flat, 600, None)


def test_recording_and_html_folder(tmp_path, capsys):
    out = tmp_path / "rec.viser"
    argv = ["view", str(FLAT_CLIP), "--record", str(out), "--html", str(tmp_path / "site"), "--frames", ":60"]
    assert main(argv) == 0
    data = out.read_bytes()
    assert len(data) > 10_000 and (tmp_path / "site" / "recording.viser").read_bytes() == data
    index = (tmp_path / "site" / "index.html").read_text()
    assert "window.__VISER_EMBED_DATA__" in index and (tmp_path / "site" / "client.html").is_file()
    assert "wrote" in capsys.readouterr().out


def test_bad_view_input_is_one_line_and_exit_2(tmp_path, capsys, zero_policy):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["view", str(FLAT_CLIP), "--port", str(port)]) == 2
    assert f"field '--port': port {port} on 127.0.0.1 is in use" in capsys.readouterr().err
    import onnx

    model = onnx.load(str(zero_policy))
    kept = [m for m in model.metadata_props if m.key != "task_file"]
    del model.metadata_props[:]
    model.metadata_props.extend(kept)
    older = tmp_path / "older.onnx"  # exported before the task file was recorded
    onnx.save(model, str(older))
    for cmd in ("view", "play"):
        assert main([cmd, str(older)]) == 2
        assert "field 'metadata.task_file': names no task file" in capsys.readouterr().err
    (tmp_path / "run").mkdir()
    assert main(["view", str(tmp_path / "run")]) == 2
    assert "export it first: egohtr-rl export" in capsys.readouterr().err
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not an onnx file")
    for argv in (["view", str(bad), "--task", str(REPO / "tasks" / "flat_cmu_01_01.toml")],):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "bad.onnx" in err and "Traceback" not in err
    assert main(["view", str(FLAT_CLIP), "--record", str(tmp_path / "x.mp4")]) == 2
    assert "expected a .viser path" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.viser"))


def test_a_policy_file_names_its_task(zero_policy, tmp_path, capsys):
    from egohtr_rl.export.sim2sim import task_of_policy

    assert task_of_policy(zero_policy) == (REPO / "tasks" / "flat_cmu_01_01.toml").resolve()
    assert main(["view", str(zero_policy), "--record", str(tmp_path / "r.viser"), "--frames", ":20"]) == 0


def test_native_viewer_without_a_display_says_so(zero_policy, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["play", str(zero_policy), "--task", str(REPO / "tasks" / "flat_cmu_01_01.toml"), "--viewer"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "field '--viewer': no display" in err and "egohtr-rl view" in err


def test_a_human_clip_is_shown_with_its_scaled_skeleton(tmp_path, capsys):
    from egohtr_rl.motion.load import LoadOptions
    from egohtr_rl.retarget.pipeline import RetargetOptions
    from egohtr_rl.viewer.content import from_human

    raw = np.load(DEMO / "climb_box_up_human.npy")[300:420]  # 1 s at 120 fps: a step towards the box
    clip = tmp_path / "clip.npy"
    np.save(clip, raw)
    boxes = DEMO / "climb_boxes.obj"
    view = from_human(clip, "holosoma_mocap", LoadOptions(), RetargetOptions(), boxes)
    n = view.num_frames
    assert n == 50 and view.skeleton_w.shape == (n, raw.shape[1], 3) and len(view.terrain) == 1
    targets = view.targets_w.shape[1]
    assert view.target_bodies_w.shape == (n, targets, 3)
    assert len(view.target_bones) == targets - 1  # every target hangs from the pelvis along the G1's tree
    # the skeleton is the input scaled to the G1: a bone keeps its length times the report's scale
    from egohtr_rl.motion.skeleton_map import load_skeleton_map

    names = load_skeleton_map("holosoma_mocap").source.joint_names
    hip_l, hip_r = names.index("LeftUpLeg"), names.index("RightUpLeg")
    raw_width = np.linalg.norm(raw[0, hip_l] - raw[0, hip_r])
    scale = float(next(line for line in view.notes if "scale" in line).split("scale ")[1].split()[0])
    assert np.linalg.norm(view.skeleton_w[0, hip_l] - view.skeleton_w[0, hip_r]) == pytest.approx(
        scale * raw_width, rel=1e-3
    )
    assert view.series["target error, mean (mm)"].mean() < 80.0
    assert view.series["penetration (mm)"].shape == (n,)
    assert main(["view", str(clip)]) == 2
    assert "a human motion: add --skeleton" in capsys.readouterr().err
    out = tmp_path / "human.viser"
    argv = ["view", str(clip), "--skeleton", "--terrain", str(boxes), "--record", str(out), "--frames", ":10"]
    assert main(argv) == 0 and out.stat().st_size > 10_000


def test_playback_follows_the_wall_clock_and_wraps():
    """Play shows the frame the clock says: 50 fps from frame 10 at t = 100 s shows frame 10 + 50 t'
    (t' seconds later), skips frames rather than slowing down, and wraps at the clip's end."""
    from egohtr_rl.viewer.server import playback_frame

    anchor = (100.0, 10, 1.0)
    assert playback_frame(anchor, 100.0, 50.0, 1250) == (10, pytest.approx(100.02))
    assert playback_frame(anchor, 100.5, 50.0, 1250) == (35, pytest.approx(100.52))
    assert playback_frame(anchor, 101.0, 50.0, 1250)[0] == 60  # an update 0.5 s late: 25 frames skipped
    assert playback_frame((100.0, 10, 2.0), 101.0, 50.0, 1250)[0] == 110  # speed 2
    assert playback_frame((100.0, 10, 0.25), 102.0, 50.0, 1250)[0] == 35  # speed 0.25
    assert playback_frame((0.0, 1240, 1.0), 1.0, 50.0, 1250)[0] == 40  # wraps
