"""benchmarks/peers/mjlab_eval.py (``mjlab.py evaluate``): mjlab's exported tracking policy replayed in plain
MuJoCo on mjlab's G1, scored with this project's start noise and failure rules.

The policies here are ONNX files built as mjlab 1.6.0's tracking export lays them out (inputs ``obs`` and
``time_step``, the action and the clip's frame as outputs, the metadata keys of
``mjlab/rl/exporter_utils.py`` and ``mjlab/tasks/tracking/rl/runner.py``, lists as 3-decimal text) with
zero or chosen weights. The G1 is mjlab 1.6.0's own XML, read from its wheel on the package index
(downloaded once into the project's cache, never committed: the repository holds no copy of a G1 model)."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import mujoco
import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from egohtr_rl.cache import cache_base
from egohtr_rl.envs.config import ResetNoise
from egohtr_rl.errors import InputError
from tests.conftest import REPO

SCRIPT = REPO / "benchmarks" / "peers" / "mjlab.py"


def _load(name: str, file: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / "peers" / file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


ev = _load("mjlab_eval", "mjlab_eval.py")
peer = _load("peer_mjlab", "mjlab.py")

ACTOR_TERMS = [
    "command",
    "motion_anchor_pos_b",
    "motion_anchor_ori_b",
    "base_lin_vel",
    "base_ang_vel",
    "joint_pos",
    "joint_vel",
    "actions",
]
# mjlab's G1 default pose (g1_constants.py: KNEES_BENT_KEYFRAME), the joints it does not name at 0
KNEES_BENT = {
    r".*_hip_pitch_joint": -0.312,
    r".*_knee_joint": 0.669,
    r".*_ankle_pitch_joint": -0.363,
    r".*_elbow_joint": 0.6,
    r"left_shoulder_roll_joint": 0.2,
    r"left_shoulder_pitch_joint": 0.2,
    r"right_shoulder_roll_joint": -0.2,
    r"right_shoulder_pitch_joint": 0.2,
}


def csv(values) -> str:
    """A list as mjlab's exporter writes it (list_to_csv_str): 3 decimals, nested lists joined by ';'."""

    def one(x):
        if isinstance(x, (list, tuple)):
            return ";".join(one(v) for v in x)
        return f"{x:.3f}" if isinstance(x, (int, float)) else str(x)

    return ",".join(one(x) for x in values)


def mjlab_wheel() -> Path:
    """mjlab's wheel, ``pip download``ed once into the project's cache; a machine that cannot reach the
    package index skips the test that needs it, saying why."""
    wheels = cache_base() / "peers" / "wheels"
    pattern = f"mjlab-{peer.MJLAB_VERSION}-*.whl"
    if not any(wheels.glob(pattern)):
        cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "-d", str(wheels)]
        done = subprocess.run([*cmd, f"mjlab=={peer.MJLAB_VERSION}"], capture_output=True, text=True)
        if done.returncode != 0:
            pytest.skip(f"mjlab {peer.MJLAB_VERSION}'s wheel could not be downloaded: {done.stderr.strip()[-200:]}")
    return next(wheels.glob(pattern))


@pytest.fixture(scope="module")
def mjlab_src() -> Path:
    """mjlab's package files (only its G1 XML is used), from its wheel (:func:`mjlab_wheel`)."""
    src = cache_base() / "peers" / f"mjlab-{peer.MJLAB_VERSION}"
    member = f"mjlab/{ev.G1_XML.as_posix()}"
    if not (src / member).is_file():
        with zipfile.ZipFile(mjlab_wheel()) as zf:
            zf.extract(member, src)
    return src


@pytest.fixture(scope="module")
def model(mjlab_src):
    return ev.build_model(ev.find_g1_xml(mjlab_src))


def joint_names(model) -> list[str]:
    return [model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]


def body_names(model) -> list[str]:
    return [model.body(i).name for i in range(1, model.nbody) if model.body(i).name != "terrain"]


def default_pose(model) -> np.ndarray:
    return np.array([next((v for p, v in KNEES_BENT.items() if re.match(p, j)), 0.0) for j in joint_names(model)])


def metadata(model, obs_names=ACTOR_TERMS) -> dict:
    """What mjlab's exporter attaches for its G1 tracking task (values through ``g1_actuators``, whose
    numbers ``test_the_g1_is_mjlabs`` checks against mjlab's)."""
    joints = joint_names(model)
    acts = {a.joint: a for a in ev.g1_actuators(tuple(joints))}
    k = len(obs_names)
    return {
        "run_path": "local",
        "joint_names": joints,
        "joint_stiffness": [acts[j].stiffness for j in joints],
        "joint_damping": [acts[j].damping for j in joints],
        "default_joint_pos": list(default_pose(model)),
        "command_names": ["motion"],
        "observation_names": list(obs_names),
        "observation_terms_scale": [1.0] * k,
        "observation_terms_flatten_history_dim": [True] * k,
        "observation_terms_history_length": [0] * k,
        "observation_terms_clip": [[float("-inf"), float("inf")]] * k,
        "action_scale": [acts[j].action_scale for j in joints],
        "anchor_body_name": "torso_link",
        "body_names": list(peer_tracked()),
    }


def peer_tracked() -> tuple[str, ...]:
    from egohtr_rl.robot import g1

    return g1.TRACKED_BODIES


def write_policy(path, model, motion: dict, meta: dict | None = None, obs_size: int = 160, weights=None):
    """An ONNX file laid out as mjlab's tracking export: actions = obs @ weights (zero by default), the
    clip's tracked bodies at the clamped time step."""
    meta = metadata(model) if meta is None else meta
    frames, joints = motion["joint_pos"].shape
    w = np.zeros((obs_size, joints), np.float32) if weights is None else np.asarray(weights, np.float32)
    bodies = [body_names(model).index(b) for b in peer_tracked()]
    inits = [numpy_helper.from_array(w, "w"), numpy_helper.from_array(np.array([frames - 1], np.int64), "last")]
    inits.append(numpy_helper.from_array(np.array([1], np.int64), "one"))
    nodes = [
        helper.make_node("MatMul", ["obs", "w"], ["actions"]),
        helper.make_node("Cast", ["time_step"], ["t64"], to=TensorProto.INT64),
        helper.make_node("Reshape", ["t64", "one"], ["t1"]),
        helper.make_node("Min", ["t1", "last"], ["t"]),
    ]
    outputs = [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, joints])]
    for name in ev.MOTION_OUTPUTS:
        table = np.asarray(motion[name], np.float32)
        table = table[:, bodies] if table.ndim == 3 else table
        inits.append(numpy_helper.from_array(table, f"{name}_all"))
        nodes.append(helper.make_node("Gather", [f"{name}_all", "t"], [name], axis=0))
        outputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, [1, *table.shape[1:]]))
    inputs = [
        helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, obs_size]),
        helper.make_tensor_value_info("time_step", TensorProto.FLOAT, [1, 1]),
    ]
    graph = helper.make_graph(nodes, "policy", inputs, outputs, inits)
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    for key, value in meta.items():
        entry = m.metadata_props.add()
        entry.key, entry.value = key, csv(value) if isinstance(value, list) else str(value)
    onnx.save(m, str(path))
    return path


def standing_motion(model, frames: int, kick_m_s: float = 0.0) -> dict:
    """The G1 standing still in its default pose (mjlab's keyframe, pelvis at 0.76 m), as mjlab's motion
    npz: the bodies from forward kinematics; ``kick_m_s``: a forward velocity at the first frame only."""
    data = mujoco.MjData(model)
    data.qpos[:3], data.qpos[3:7] = (0.0, 0.0, 0.76), (1.0, 0.0, 0.0, 0.0)
    data.qpos[7:] = default_pose(model)  # the hinges follow the free joint, in model order
    mujoco.mj_kinematics(model, data)
    ids = [model.body(b).id for b in body_names(model)]
    out = {
        "joint_pos": np.tile(data.qpos[7:], (frames, 1)),
        "joint_vel": np.zeros((frames, model.nv - 6)),
        "body_pos_w": np.tile(data.xpos[ids], (frames, 1, 1)),
        "body_quat_w": np.tile(data.xquat[ids], (frames, 1, 1)),
        "body_lin_vel_w": np.zeros((frames, len(ids), 3)),
        "body_ang_vel_w": np.zeros((frames, len(ids), 3)),
        "fps": np.array([50.0]),
    }
    out["body_lin_vel_w"][0, :, 0] = kick_m_s
    return out


def save_motion(path, motion: dict):
    np.savez(path, **motion)
    return path


@pytest.fixture(scope="module")
def flat_clip(tmp_path_factory):
    """The shipped flat CMU clip in mjlab's motion format (``mjlab.py motion``)."""
    out = tmp_path_factory.mktemp("clip") / "motion.npz"
    peer.write_motion(REPO / "tasks" / "flat_cmu_01_01.toml", out)
    return out


def replay_of(model, tmp_path, motion: dict, meta=None, obs_size=160, weights=None):
    policy = ev.load_policy(write_policy(tmp_path / "policy.onnx", model, motion, meta, obs_size, weights))
    return ev.Replay(model, policy, {k: np.asarray(motion[k], np.float64) for k in ev.MOTION_ARRAYS})


# ------------------------------------------------------------------------------------------- the model


def test_the_g1_is_mjlabs(model):
    """mjlab's G1 gains (BeyondMimic's numbers: Kp = armature (2 pi 10 Hz)^2, Kd = 4 armature 2 pi 10 Hz),
    effort limits and armatures, its collision policy and physics options."""
    acts = {a.joint: a for a in ev.g1_actuators(tuple(joint_names(model)))}
    assert len(acts) == 29 and model.nu == 29
    for joint, kp, kd, effort in (
        ("left_elbow_joint", 14.2506, 0.9072, 25.0),
        ("left_hip_pitch_joint", 40.1792, 2.5579, 88.0),
        ("left_knee_joint", 99.0984, 6.3088, 139.0),
        ("left_wrist_yaw_joint", 16.7783, 1.0681, 5.0),
        ("right_ankle_pitch_joint", 28.5012, 1.8144, 50.0),
        ("waist_roll_joint", 28.5012, 1.8144, 50.0),
        ("waist_yaw_joint", 40.1792, 2.5579, 88.0),
    ):
        a = acts[joint]
        assert (a.stiffness, a.damping, a.effort_limit) == pytest.approx((kp, kd, effort), abs=1e-4)
        assert a.action_scale == pytest.approx(0.25 * effort / kp, rel=1e-4)
        i = model.actuator(joint).id
        assert model.actuator_gainprm[i, 0] == pytest.approx(kp, abs=1e-4)
        assert model.actuator_biasprm[i, 1:3] == pytest.approx([-kp, -kd], abs=1e-4)
        assert model.actuator_forcerange[i] == pytest.approx([-effort, effort])
        assert model.actuator_ctrllimited[i] == 0
        assert model.dof_armature[model.joint(joint).dofadr[0]] == pytest.approx(a.armature)
    foot, shin = model.geom("left_foot3_collision").id, model.geom("left_shin_collision").id
    assert (model.geom_condim[foot], model.geom_priority[foot], model.geom_friction[foot, 0]) == (3, 1, 0.6)
    assert (model.geom_condim[shin], model.geom_contype[shin], model.geom_conaffinity[shin]) == (1, 1, 1)
    assert model.geom_type[model.geom("terrain").id] == mujoco.mjtGeom.mjGEOM_PLANE
    assert (model.opt.timestep, model.opt.iterations, model.opt.ls_iterations) == (0.005, 10, 20)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert body_names(model) == list(peer.G1_BODIES) and joint_names(model) == list(peer.G1_JOINTS)


# ------------------------------------------------------------------------------------------- (a) observation


def test_the_observation_is_mjlabs_actor_vector(model, tmp_path, flat_clip):
    """For a noisy start state of the flat clip, each term of the 160-value vector against MuJoCo's own
    computation of it: the command of the frame asked for, the anchor pose error from the body rotation
    matrices, the IMU velocities from ``mj_objectVelocity``, the joints relative to mjlab's default pose."""
    motion = dict(np.load(flat_clip))
    replay = replay_of(model, tmp_path, motion)
    data = mujoco.MjData(model)
    replay.reset(data, np.random.default_rng(3))
    data.qvel[:] += np.random.default_rng(4).uniform(-0.3, 0.3, model.nv)  # velocities of every kind
    mujoco.mj_forward(model, data)
    last = np.random.default_rng(5).uniform(-1, 1, 29)
    frame = 7
    obs = replay.observe(data, frame, last)
    assert obs.shape == (160,)
    part, at = {}, 0
    for name, size in zip(ACTOR_TERMS, (58, 3, 6, 3, 3, 29, 29, 29)):
        part[name], at = obs[at : at + size], at + size

    np.testing.assert_allclose(
        part["command"], np.concatenate([motion["joint_pos"][frame], motion["joint_vel"][frame]])
    )
    torso = model.body("torso_link").id
    b = body_names(model).index("torso_link")
    r = data.xmat[torso].reshape(3, 3)
    np.testing.assert_allclose(
        part["motion_anchor_pos_b"], r.T @ (motion["body_pos_w"][frame, b] - data.xpos[torso]), atol=1e-6
    )
    r_ref = np.zeros(9)
    mujoco.mju_quat2Mat(r_ref, motion["body_quat_w"][frame, b].astype(np.float64))
    np.testing.assert_allclose(part["motion_anchor_ori_b"], (r.T @ r_ref.reshape(3, 3))[:, :2].ravel(), atol=1e-6)
    vel = np.zeros(6)  # [angular, linear] of the IMU site, in its own frame
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, model.site("imu_in_pelvis").id, vel, 1)
    np.testing.assert_allclose(part["base_lin_vel"], vel[3:], atol=1e-9)
    np.testing.assert_allclose(part["base_ang_vel"], vel[:3], atol=1e-9)
    np.testing.assert_allclose(part["base_ang_vel"], data.qvel[3:6], atol=1e-9)  # the site is not rotated
    np.testing.assert_allclose(part["joint_pos"], data.qpos[7:] - default_pose(model), atol=1e-12)
    np.testing.assert_allclose(part["joint_vel"], data.qvel[6:])
    np.testing.assert_allclose(part["actions"], last)

    # mjlab's actor noise (--mjlab-obs-noise): within its half-widths, none on the command and the action
    noisy = replay.observe(data, frame, last, np.random.default_rng(6))
    width = dict(ev.MJLAB_OBS_NOISE, command=0.0, actions=0.0)
    at = 0
    for name, size in zip(ACTOR_TERMS, (58, 3, 6, 3, 3, 29, 29, 29)):
        d = np.abs(noisy[at : at + size] - obs[at : at + size])
        assert np.all(d <= width[name]) and (width[name] == 0) == np.all(d == 0), name
        at += size
    # a term's scale and clip from the file's metadata, applied after the noise as mjlab applies them
    meta = metadata(model)
    meta["observation_terms_scale"][6] = 0.05
    meta["observation_terms_clip"][5] = [-0.01, 0.01]
    scaled = replay_of(model, tmp_path, motion, meta).observe(data, frame, last)
    np.testing.assert_allclose(scaled[73:102], np.clip(part["joint_pos"], -0.01, 0.01))
    np.testing.assert_allclose(scaled[102:131], 0.05 * part["joint_vel"], rtol=1e-12)

    # the variant without state estimation drops two terms; the file's order is the vector's
    names = [t for t in ACTOR_TERMS if t not in ("motion_anchor_pos_b", "base_lin_vel")]
    lean = replay_of(model, tmp_path, motion, metadata(model, names), obs_size=154)
    lean_obs = lean.observe(data, frame, last)
    assert lean_obs.shape == (154,)
    np.testing.assert_allclose(lean_obs, np.concatenate([part[n] for n in names]))


def test_the_start_is_the_first_frame_plus_the_projects_reset_noise(model, tmp_path, flat_clip):
    """Noise-free: exactly the reference's first frame; noisy: inside ``ResetNoise``'s ranges."""
    motion = dict(np.load(flat_clip))
    replay = replay_of(model, tmp_path, motion)
    data = mujoco.MjData(model)
    replay.reset(data, None)
    pelvis = body_names(model).index("pelvis")
    np.testing.assert_allclose(data.qpos[:3], motion["body_pos_w"][0, pelvis], atol=1e-6)
    np.testing.assert_allclose(data.qvel[:3], motion["body_lin_vel_w"][0, pelvis], atol=1e-6)
    n = ResetNoise()
    rng = np.random.default_rng(0)
    for _ in range(20):
        replay.reset(data, rng)
        d = data.qpos[:3] - motion["body_pos_w"][0, pelvis]
        assert np.all(np.abs(d) <= [n.pos_xy_m, n.pos_xy_m, n.pos_z_m])
        dv = data.qvel[:3] - motion["body_lin_vel_w"][0, pelvis]
        assert np.all(np.abs(dv) <= [n.lin_vel_m_s, n.lin_vel_m_s, n.lin_vel_z_m_s])
        assert np.all(np.abs(data.qpos[7:] - motion["joint_pos"][0]) <= n.joint_pos_rad + 1e-6)
        # the rotation noise: at most sqrt(2 roll^2 + yaw^2) away from the reference
        dq = np.zeros(4)
        mujoco.mju_mulQuat(dq, data.qpos[3:7], motion["body_quat_w"][0, pelvis] * [1, -1, -1, -1])
        assert 2 * np.arccos(min(1.0, abs(dq[0]))) <= np.hypot(np.sqrt(2) * n.rot_rad, n.yaw_rad) + 1e-6


# ------------------------------------------------------------------------------------------- (b) scoring


def test_zero_actions_reach_the_end_of_a_short_stand(model, tmp_path):
    """A policy that outputs 0 (targets = mjlab's default pose) on a reference standing in that pose, for
    0.5 s: the noise-free episode reaches the last frame before the G1 has tipped far (the next test),
    so it scores as a success, its steps the clip's frames but the first."""
    replay = replay_of(model, tmp_path, standing_motion(model, 25))
    run = replay.episode(None)
    assert run["termination"] is None and run["end_frame"] == 24 and run["steps"] == 24


def test_zero_actions_fall_and_fail_where_an_independent_replay_says(model, tmp_path):
    """Held at mjlab's default pose by its PD gains alone (zero actions), the G1 standing on a still
    reference tips over and falls: its ankles' Kp (2 x 28.5 N m/rad) is far below what holding a 35 kg
    body upright asks. The harness ends the episode at the frame where a plain loop (default-pose targets,
    4 steps of 5 ms per frame, the project's thresholds on torso height, torso gravity z and end-effector
    heights, read right after ``mj_step`` as the project's env reads them) first sees one crossed, and
    that loop, run on, ends with the pelvis on the ground."""
    frames = 150
    motion = standing_motion(model, frames)
    replay = replay_of(model, tmp_path, motion)
    run = replay.episode(None)
    assert run["termination"] in ("anchor_height", "gravity", "end_effector_height")
    assert 20 <= run["end_frame"] <= 100, run  # a second or so of tipping, not the first frame

    data = mujoco.MjData(model)
    names = body_names(model)
    data.qpos[:3], data.qpos[3:7] = motion["body_pos_w"][0, 0], motion["body_quat_w"][0, 0]
    data.qpos[7:] = motion["joint_pos"][0]
    for j, q in zip(joint_names(model), default_pose(model)):
        data.ctrl[model.actuator(j).id] = q
    mujoco.mj_forward(model, data)
    torso, t = model.body("torso_link").id, names.index("torso_link")
    ee = ("left_ankle_roll_link", "right_ankle_roll_link", "left_wrist_yaw_link", "right_wrist_yaw_link")
    first = None
    for frame in range(1, frames):
        mujoco.mj_step(model, data, 4)
        ref_z = motion["body_pos_w"][frame, :, 2]
        ref_r = np.zeros(9)
        mujoco.mju_quat2Mat(ref_r, motion["body_quat_w"][frame, t])
        height = abs(data.xpos[torso, 2] - ref_z[t]) > 0.25
        gravity = abs(data.xmat[torso, 8] - ref_r[8]) > 0.8  # gravity z in the torso frame: -R[2, 2]
        hands_feet = any(abs(data.xpos[model.body(b).id, 2] - ref_z[names.index(b)]) > 0.25 for b in ee)
        if first is None and (height or gravity or hands_feet):
            first = frame
        mujoco.mj_forward(model, data)
    assert run["end_frame"] == first
    assert data.qpos[2] < 0.3  # the pelvis (0.76 m standing) lies on the ground


def test_evaluate_scores_noisy_trials_and_writes_its_json(model, mjlab_src, tmp_path):
    """The CLI on a short standing clip: SR, body error, episode fraction and each trial's end, as JSON."""
    motion = standing_motion(model, 30)
    clip = save_motion(tmp_path / "motion.npz", motion)
    policy = write_policy(tmp_path / "policy.onnx", model, motion)
    out = tmp_path / "eval.json"
    args = ["evaluate", "--onnx", str(policy), "--motion", str(clip), "--mjlab-src", str(mjlab_src)]
    done = run_cli(*args, "--trials", "3", "--seed", "1", "--json", str(out))
    assert done.returncode == 0, done.stderr
    assert "3 noisy trials over 30 frames: SR" in done.stdout
    result = json.loads(out.read_text())
    assert result["trials"] == 3 and result["frames"] == 30 and len(result["episodes"]) == 3
    assert 0.0 <= result["success_rate"] <= 1.0 and result["success_noise_free"] == 1.0
    assert 0.0 < result["mean_episode_fraction"] <= 1.0 and result["body_pos_error_mm"] > 0
    assert result["reset_noise"]["lin_vel_m_s"] == ResetNoise().lin_vel_m_s
    assert sum(result["terminations_first_frame"].values()) == 3


# ------------------------------------------------------------------------------------------- (c) bad input


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, env=env)


def test_a_policy_or_clip_it_cannot_read_is_one_line_naming_the_file_and_field(model, mjlab_src, tmp_path):
    motion = standing_motion(model, 20)
    clip = save_motion(tmp_path / "motion.npz", motion)
    meta = metadata(model)
    del meta["action_scale"]
    bad_policy = write_policy(tmp_path / "no_scale.onnx", model, motion, meta)
    policy = write_policy(tmp_path / "policy.onnx", model, motion)
    del motion["body_quat_w"]
    bad_clip = save_motion(tmp_path / "no_quat.npz", motion)
    for onnx_file, npz, names in (
        (bad_policy, clip, ("no_scale.onnx", "metadata.action_scale", "missing")),
        (policy, bad_clip, ("no_quat.npz", "body_quat_w", "missing")),
    ):
        done = run_cli("evaluate", "--onnx", str(onnx_file), "--motion", str(npz), "--mjlab-src", str(mjlab_src))
        assert done.returncode == 2, done.stderr
        assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1
        assert all(n in done.stderr for n in names), done.stderr


def test_mismatches_are_refused_before_any_episode(model, tmp_path):
    """Another robot's gains, another joint order, an observation the file's input cannot hold, another
    clip than the one baked into the policy, another frame rate, no G1 under --mjlab-src."""
    motion = standing_motion(model, 20)
    arrays = {k: motion[k] for k in ev.MOTION_ARRAYS}

    def refused(meta=None, obs_size=160, clip=None, field=""):
        path = write_policy(tmp_path / "p.onnx", model, motion, meta, obs_size)
        with pytest.raises(InputError, match=re.escape(field)) as err:
            ev.Replay(model, ev.load_policy(path), arrays if clip is None else clip)
        assert "p.onnx" in str(err.value)
        return str(err.value)

    meta = metadata(model)
    meta["joint_stiffness"] = [2 * k for k in meta["joint_stiffness"]]
    assert "another robot configuration" in refused(meta, field="metadata.joint_stiffness")
    meta = metadata(model)
    meta["joint_names"] = list(reversed(meta["joint_names"]))
    refused(meta, field="metadata.joint_names")
    refused(obs_size=150, field="graph.obs")
    meta = metadata(model, [*ACTOR_TERMS, "height_scan"])
    refused(meta, field="metadata.observation_names")
    other = dict(arrays, joint_pos=arrays["joint_pos"] + 0.1)
    assert "another clip" in refused(clip=other, field="joint_pos")

    save_motion(tmp_path / "m30.npz", dict(motion, fps=np.array([30.0])))
    with pytest.raises(InputError, match=r"m30.npz: field 'fps': 30"):
        ev.load_motion(tmp_path / "m30.npz", 29, 30)
    save_motion(tmp_path / "short.npz", dict(motion, body_pos_w=motion["body_pos_w"][:, :20]))
    with pytest.raises(InputError, match=r"short.npz: field 'body_pos_w': shape \(20, 20, 3\), expected \(20, 30, 3\)"):
        ev.load_motion(tmp_path / "short.npz", 29, 30)
    with pytest.raises(InputError, match=r"no mjlab/asset_zoo/robots/unitree_g1/xmls/g1.xml under it"):
        ev.find_g1_xml(tmp_path)
