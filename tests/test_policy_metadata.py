"""A policy file's metadata is parsed in one place (``egohtr_rl.export.policy_file``): every field that is
missing or does not parse ends ``play`` and ``view`` with exit 2 and one line naming the file and
``metadata.<key>``, with no traceback, before any rollout (export's replay runs the same ``play``)."""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path

import numpy as np
import onnx
import pytest

from egohtr_rl.cli import main
from egohtr_rl.export.policy_file import OPTIONAL, REQUIRED, TEXT, parse_metadata, read_metadata
from egohtr_rl.export.sim2sim import load_onnx_policy
from egohtr_rl.robot import g1
from tests.conftest import REPO, cli
from tests.viewer.policies import small_policy_bytes

FLAT_TASK = REPO / "tasks" / "flat_cmu_01_01.toml"
FRAMES = 5
# The actor layout export writes for the default env config (a 1.6 x 1 m height scan at 0.1 m).
LAYOUT = (
    ("base_ang_vel_b", 3),
    ("projected_gravity_b", 3),
    ("joint_pos_rel", 29),
    ("joint_vel", 29),
    ("last_action", 29),
    ("command", 58),
    ("anchor_pos_b", 3),
    ("anchor_rot_b", 6),
    ("height_scan", 187),
    ("base_lin_vel_b", 3),
)
N_OBS = sum(size for _, size in LAYOUT)


def csv(values) -> str:
    return ",".join(f"{v:.6g}" if isinstance(v, (float, np.floating)) else str(v) for v in values)


def export_like_metadata() -> dict[str, str]:
    """The fields ``export_run.metadata`` writes (``tests/test_export.py`` checks the key sets agree)."""
    gains = g1.gains()
    return {
        "joint_names": csv(g1.actuated_joint_names()),
        "joint_names_sdk_order": csv(g1.SDK_JOINT_ORDER),
        "joint_stiffness": csv(gains.stiffness),
        "joint_damping": csv(gains.damping),
        "default_joint_pos": csv(g1.default_joint_pos()),
        "action_scale": csv(gains.action_scale),
        "anchor_body_name": g1.ANCHOR_BODY,
        "body_names": csv(g1.TRACKED_BODIES),
        "observation_names": csv(f"{n}:{s}" for n, s in LAYOUT),
        "command_frames": "1",
        "control_dt": "0.02",
        "task": "flat_cmu_01_01",
        "task_file": "tasks/flat_cmu_01_01.toml",
        "task_file_sha256": hashlib.sha256(FLAT_TASK.read_bytes()).hexdigest(),
        "motion": "assets/demo/flat_cmu_01_01_g1.npz",
        "motion_sha256": "0" * 64,
        "motion_frames": str(FRAMES),
        "package": "egohtr-rl test",
        "height_scan_size_m": "1.6,1",
        "height_scan_spacing_m": "0.1",
        "height_scan": "grid 1.6x1 m at 0.1 m, 187 points",
    }


JOINTS = export_like_metadata()["joint_names"].split(",")
# (field, malformed value, what the message says); None as the value: the field is left out.
MALFORMED = [
    ("joint_names", None, "missing"),
    ("joint_names", "left_hip_pitch_joint", "expected the 29 G1 joint names once each"),
    ("joint_names", csv(JOINTS[:-1] + JOINTS[:1]), "expected the 29 G1 joint names once each"),
    ("joint_names", csv(JOINTS[:-1] + ["tail_joint"]), "not G1 names: tail_joint"),
    ("joint_names_sdk_order", csv(g1.SDK_JOINT_ORDER[:28]), "expected the 29 G1 joint names once each"),
    ("joint_stiffness", "40,99", "expected 29 comma-separated finite values >= 0"),
    ("joint_damping", csv(["nan"] * 29), "expected 29 comma-separated finite values >= 0"),
    ("joint_damping", csv([-1.0] * 29), "expected 29 comma-separated finite values >= 0"),
    ("default_joint_pos", None, "missing"),
    ("default_joint_pos", csv(["zero"] * 29), "expected 29 comma-separated finite joint angles"),
    ("default_joint_pos", csv([0.1] * 28), "expected 29 comma-separated finite joint angles"),
    ("action_scale", None, "missing"),
    ("action_scale", csv([0.0] * 29), "expected 29 comma-separated finite scales > 0"),
    ("anchor_body_name", None, "missing"),
    ("anchor_body_name", "head_link", "expected one of body_names"),
    ("body_names", None, "missing"),
    ("body_names", "pelvis,no_such_link", "not G1 names: no_such_link"),
    ("body_names", "pelvis,pelvis", "expected G1 body names once each"),
    ("body_names", "pelvis,torso_link", "2 bodies, but the graph's body_pos_w output"),
    ("observation_names", None, "missing"),
    ("observation_names", csv(n for n, _ in LAYOUT), "entry 'base_ang_vel_b' has no positive size"),
    ("observation_names", "base_ang_vel_b:three", "has no positive size"),
    ("observation_names", "base_ang_vel_b:0", "has no positive size"),
    ("observation_names", "no_such_term:3", "unknown observation term(s) no_such_term"),
    ("observation_names", "base_ang_vel_b:3,base_ang_vel_b:3", "expected each term once"),
    ("observation_names", "base_ang_vel_b:3", f"the terms add up to 3 values, but the graph's obs input has {N_OBS}"),
    ("command_frames", "two", "expected a whole number >= 1"),
    ("command_frames", "0", "expected a whole number >= 1"),
    ("command_frames", "3", "3 frames of 29 joint positions and velocities are 174 values"),
    ("control_dt", None, "missing"),
    ("control_dt", "fast", "expected a positive number of seconds"),
    ("control_dt", "-0.02", "expected a positive number of seconds"),
    ("control_dt", "inf", "expected a positive number of seconds"),
    ("motion_frames", None, "missing"),
    ("motion_frames", "many", "expected a whole number >= 1"),
    ("motion_frames", "0", "expected a whole number >= 1"),
    ("motion_frames", str(FRAMES + 2), f"{FRAMES + 2} frames, but the graph holds a clip of {FRAMES}"),
    ("height_scan_size_m", None, "missing: height_scan_spacing_m is given, and a height scan needs both"),
    ("height_scan_size_m", "1.6", "expected 2 comma-separated finite lengths in metres > 0"),
    ("height_scan_size_m", "1.6,-1", "expected 2 comma-separated finite lengths in metres > 0"),
    ("height_scan_size_m", "2,1", "a 2 x 1 m grid at 0.1 m has 231 points, but observation_names gives"),
    ("height_scan_spacing_m", None, "missing: height_scan_size_m is given"),
    ("height_scan_spacing_m", "0", "expected a finite spacing in metres > 0"),
    ("task_file", " ", "expected the path of a task file"),
    ("task_file_sha256", "abc", "expected a SHA-256 of 64 hexadecimal digits"),
    ("motion_sha256", "Z" * 64, "expected a SHA-256 of 64 hexadecimal digits"),
]
IDS = [f"{key}-{'missing' if value is None else i}" for i, (key, value, _) in enumerate(MALFORMED)]


def with_field(key: str, value: str | None) -> dict[str, str]:
    meta = export_like_metadata()
    if value is None:
        del meta[key]
    else:
        meta[key] = value
    return meta


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    path = tmp_path_factory.mktemp("policy") / "good.onnx"
    path.write_bytes(small_policy_bytes(export_like_metadata(), N_OBS, FRAMES))
    return path


def test_every_field_has_a_malformed_case():
    assert set(export_like_metadata()) == set(REQUIRED) | set(OPTIONAL) | set(TEXT)
    assert {key for key, _, _ in MALFORMED} == set(REQUIRED) | set(OPTIONAL)
    assert {key for key, value, _ in MALFORMED if value is None} >= set(REQUIRED)


def test_a_good_file_parses_to_its_values(good):
    policy = load_onnx_policy(good)
    meta = policy.metadata
    assert meta.joint_names == tuple(JOINTS) and meta.body_names == g1.TRACKED_BODIES
    assert meta.anchor_body_name == "torso_link" and meta.body_names[meta.anchor_index] == "torso_link"
    np.testing.assert_allclose(meta.action_scale, g1.gains().action_scale, rtol=1e-5)
    np.testing.assert_allclose(meta.default_joint_pos, g1.default_joint_pos(), atol=1e-6)
    assert meta.observations == LAYOUT and meta.command_frames == 1 and meta.control_dt_s == 0.02
    assert meta.motion_frames == FRAMES == len(policy.reference["joint_pos"])
    assert meta.scan.size_m == (1.6, 1.0) and meta.scan.spacing_m == 0.1 and meta.scan.num_points == 187
    assert meta.task_file == Path("tasks/flat_cmu_01_01.toml") and read_metadata(good).task_file == meta.task_file
    assert meta.substeps(0.005, good) == 4
    with pytest.raises(ValueError, match="field 'metadata.control_dt': 0.02 s is shorter than the physics step"):
        meta.substeps(0.05, good)


def test_a_height_scan_term_needs_the_grid():
    meta = with_field("height_scan_size_m", None)
    del meta["height_scan_spacing_m"]
    with pytest.raises(ValueError, match="field 'metadata.height_scan_size_m': the policy observes a height scan but"):
        parse_metadata(meta)
    meta["observation_names"] = csv(f"{n}:{s}" for n, s in LAYOUT if n != "height_scan")
    assert parse_metadata(meta).scan is None


def test_files_from_before_command_frames_derive_it():
    meta = with_field("command_frames", None)
    assert parse_metadata(meta).command_frames == 1
    meta["observation_names"] = meta["observation_names"].replace("command:58", "command:116")
    assert parse_metadata(meta).command_frames == 2
    meta["observation_names"] = meta["observation_names"].replace("command:116", "command:100")
    with pytest.raises(ValueError, match="field 'metadata.observation_names': the command term's 100 values"):
        parse_metadata(meta)


@pytest.mark.parametrize(("key", "value", "needle"), MALFORMED, ids=IDS)
def test_a_malformed_field_is_exit_2_and_one_line(key, value, needle, tmp_path, capsys):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(small_policy_bytes(with_field(key, value), N_OBS, FRAMES))
    commands = [
        ["play", str(bad), "--task", str(FLAT_TASK)],
        ["view", str(bad), "--task", str(FLAT_TASK), "--record", str(tmp_path / "r.viser")],
    ]
    if key != "task_file":  # without --task a bad file is refused while its task is looked up
        commands.append(["play", str(bad)])
    for argv in commands:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert f"{bad}: field 'metadata.{key}': " in err and needle in err, err
    assert not (tmp_path / "r.viser").exists()


def test_a_layout_without_sizes_gives_no_traceback_from_the_command(tmp_path):
    """The issue's case, through the installed command: an observation layout whose entries lack sizes."""
    bad = tmp_path / "bad.onnx"
    meta = with_field("observation_names", csv(n for n, _ in LAYOUT))
    bad.write_bytes(small_policy_bytes(meta, N_OBS, FRAMES))
    run = subprocess.run(
        cli("play", str(bad), "--task", str(FLAT_TASK)),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr and run.stderr.count("\n") == 1, run.stderr
    assert f"{bad}: field 'metadata.observation_names': " in run.stderr and "has no positive size" in run.stderr


def test_a_graph_that_is_not_a_policy_is_named(tmp_path, capsys):
    model = onnx.load_from_string(small_policy_bytes(export_like_metadata(), N_OBS, FRAMES))
    model.graph.output.pop()  # body_ang_vel_w
    bad = tmp_path / "bad.onnx"
    onnx.save(model, str(bad))
    assert main(["play", str(bad), "--task", str(FLAT_TASK)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: field 'graph': expected inputs obs, time_step and outputs actions, joint_pos" in err
    assert err.count("\n") == 1
