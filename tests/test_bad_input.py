"""Every user mistake: exit status 2, one line naming the file or option, no traceback, nothing written.

Each case runs one subcommand in-process on inputs built once per module; all fail before any JAX
compilation. Classes: schema (typos, wrong types), corrupt (empty, truncated, garbage files), kind
(the wrong kind of file), option (numbers out of range), output (paths that cannot be written),
degenerate (inputs that would give a meaningless result).
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Callable

import flax.serialization
import numpy as np
import pytest

from egohtr_rl.cli import main
from tests.conftest import DEMO, REPO, cli, write_bvh

HOLOSOMA_MAP = REPO / "egohtr_rl" / "skeletons" / "holosoma_mocap.toml"
FLAT_TASK = REPO / "tasks" / "flat_cmu_01_01.toml"
G1_NPZ = DEMO / "flat_cmu_01_01_g1.npz"
BOXES = DEMO / "climb_boxes.obj"
BVH_HIERARCHY = """
ROOT Hips
{
 OFFSET 0 0 0
 CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
 JOINT Head
 {
  OFFSET 0 60 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  End Site
  {
   OFFSET 0 10 0
  }
 }
 JOINT LeftFoot
 {
  OFFSET 10 -90 0
  CHANNELS 3 Zrotation Xrotation Yrotation
 }
}"""
# A directory no one (not even root) can create files in, for the unwritable-output cases.
UNWRITABLE = Path("/sys")


def _task(body: str) -> str:
    return f'[motion]\nreference = "{G1_NPZ}"\n{body}\n'


def _map(old: str, new: str) -> str:
    text = HOLOSOMA_MAP.read_text()
    assert old in text
    return text.replace(old, new, 1)


def _run_config() -> dict:
    from egohtr_rl.train.config import load_run_config, to_dict

    return json.loads(json.dumps(to_dict(load_run_config(FLAT_TASK))))


def _run_dir(root: Path, name: str, config: str | None, checkpoint: bytes | None, suffix: str = ".pkl") -> Path:
    d = root / name
    (d / "checkpoints").mkdir(parents=True)
    if config is not None:
        (d / "config.json").write_text(config)
    if checkpoint is not None:
        (d / "checkpoints" / f"step_000000000001{suffix}").write_bytes(checkpoint)
    return d


class _RunsCode:
    """A pickle of this runs a shell command when loaded."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture(scope="module")
def f(tmp_path_factory) -> SimpleNamespace:
    """Every bad (and a few good) input, written once."""
    root = tmp_path_factory.mktemp("inputs")
    n = SimpleNamespace(root=root)
    human = np.load(DEMO / "climb_box_up_human.npy")[:60]
    np.save(root / "human.npy", human)
    n.human = root / "human.npy"
    n.g1 = G1_NPZ
    n.bvh = write_bvh(root / "walk.bvh", BVH_HIERARCHY, np.zeros((4, 12)))
    for name, data in (("empty.npy", b""), ("empty.npz", b""), ("text.npy", b"1 2 3\n"), ("empty.bvh", b"")):
        (root / name).write_bytes(data)
    npy = (root / "human.npy").read_bytes()
    (root / "truncated.npy").write_bytes(npy[: len(npy) // 2])
    g1 = G1_NPZ.read_bytes()
    (root / "truncated.npz").write_bytes(g1[: len(g1) // 2])
    np.savez(root / "smplx.npz", poses=np.zeros((3, 165)), trans=np.zeros((3, 3)))
    with np.load(G1_NPZ) as data:
        arrays = {k: data[k] for k in data.files}
    one = {k: (v[:1] if v.ndim and v.shape[0] == arrays["joint_pos"].shape[0] else v) for k, v in arrays.items()}
    np.savez(root / "g1_one_frame.npz", **one)
    np.savez(
        root / "g1_three_frames.npz",
        **{k: (v[:3] if v.ndim and v.shape[0] == arrays["joint_pos"].shape[0] else v) for k, v in arrays.items()},
    )
    # transforms
    (root / "empty.txt").write_text("")
    (root / "garbage.txt").write_text("identity please\n")
    np.save(root / "t3x3.npy", np.eye(3))
    (root / "empty.obj").write_text("")
    # task files
    tasks = {
        "typo_top": 'nmae = "x"\n' + _task(""),
        "typo_motion": '[motion]\nrefrence = "x.npz"\n',
        "typo_terrain": _task('[terrain]\nmseh = "boxes.obj"'),
        "reference_int": "[motion]\nreference = 5\n",
        "seed_str": 'seed = "abc"\n' + _task(""),
        "scale_typo": _task('[terrain]\nscale = "scaledd"'),
        "env_typo": _task("[env]\nheigth_scan = false"),
        "obs_unknown": _task('[env]\nobservations = ["base_ang_vel_b", "base_height"]'),
        "obs_not_names": _task("[env]\nobservations = [1, 2]"),
        "reward_unknown": _task('[env.rewards]\nterms = ["body_pos", "stay_alive"]'),
        "ppo_str": _task('[ppo]\nnum_envs = "many"'),
        "ppo_zero": _task("[ppo]\nnum_envs = 0"),
        "reward_str": _task('[env.rewards]\nbody_pos = "1"'),
        "hidden_int": _task("[ppo]\npolicy_hidden = 5"),
        "kp_short": _task("[env.hardware]\nkp_scale = [1.0]"),
        "no_motion": 'name = "x"\n',
        "not_toml": "[motion\nreference = 1\n",
        "margin_neg": _task("[terrain]\npair_margin_m = -1"),
        "threads_zero": _task('[env]\nphysics = "native"\nnative_threads = 0'),
        "warp_size_native": _task('[env]\nphysics = "native"\nwarp_contacts_per_env = 64'),
        "physics_typo": _task('[env]\nphysics = "mujoco"'),
        "window_reversed": _task("window_s = [3.0, 1.0]"),
        "window_past_end": _task("window_s = [0.0, 60.0]"),
    }
    for name, text in tasks.items():
        (root / f"task_{name}.toml").write_text(text)
    # skeleton maps
    maps = {
        "typo_top": ('name = "holosoma_mocap"', 'name = "holosoma_mocap"\nbodys = []'),
        "typo_source": ("fps = 120.0", "fps = 120.0\njoint_name = []"),
        "typo_body": ("pos_weight = 4.0", "pos_wieght = 4.0"),
        "weight_str": ("pos_weight = 4.0", 'pos_weight = "4"'),
        "weight_neg": ("pos_weight = 4.0", "pos_weight = -4.0"),
        "offset_scalar": ("offset_m = [0.0, 0.0, 0.12]", "offset_m = 0.12"),
        "frame_typo": ('frame = "pelvis"', 'frame = "pelvs"'),
        "landmark_typo": ('left_hip = "LeftUpLeg"', 'left_hipp = "LeftUpLeg"'),
        "fps_zero": ("fps = 120.0", "fps = 0"),
        "human_int": ('human = ["LeftUpLeg", "RightUpLeg"]', "human = 5"),
        "unit_typo": ('unit = "m"', 'unit = "meters"'),
    }
    for name, (old, new) in maps.items():
        (root / f"map_{name}.toml").write_text(_map(old, new))
    # metrics joint maps
    for name, text in (
        ("typo_top", '[joint]\nHips = "Hips"\n'),
        ("typo_roles", '[joints]\nHips = "Hips"\n[roles]\nleft_hp = "Hips"\n'),
        ("value_int", "[joints]\nHips = 5\n"),
        ("empty", ""),
    ):
        (root / f"joints_{name}.toml").write_text(text)
    # run directories
    cfg = _run_config()
    good_ckpt = pickle.dumps({"step": 1, "params": {}})
    n.run_empty_cfg = _run_dir(root, "run_empty_cfg", "", good_ckpt)
    n.run_garbage_cfg = _run_dir(root, "run_garbage_cfg", "{not json", good_ckpt)
    n.run_list_cfg = _run_dir(root, "run_list_cfg", "[]", good_ckpt)
    n.run_typo_cfg = _run_dir(
        root, "run_typo_cfg", json.dumps({"tsak": cfg["task"], "env": cfg["env"], "ppo": cfg["ppo"]}), good_ckpt
    )
    n.run_ppo_typo = _run_dir(root, "run_ppo_typo", json.dumps(cfg | {"ppo": cfg["ppo"] | {"num_envz": 4}}), good_ckpt)
    n.run_no_task_path = _run_dir(root, "run_no_task_path", json.dumps(cfg | {"task": {"name": "x"}}), good_ckpt)
    n.run_trunc_ckpt = _run_dir(root, "run_trunc_ckpt", json.dumps(cfg), good_ckpt[: len(good_ckpt) // 2])
    n.run_garbage_ckpt = _run_dir(root, "run_garbage_ckpt", json.dumps(cfg), b"this is not a pickle")
    n.run_empty_ckpt = _run_dir(root, "run_empty_ckpt", json.dumps(cfg), b"")
    n.run_list_ckpt = _run_dir(root, "run_list_ckpt", json.dumps(cfg), pickle.dumps([1, 2]))
    n.run_no_ckpt = _run_dir(root, "run_no_ckpt", json.dumps(cfg), None)
    n.code_marker = root / "code_ran"
    n.run_code_ckpt = _run_dir(
        root, "run_code_ckpt", json.dumps(cfg), pickle.dumps({"step": 1, "params": _RunsCode(n.code_marker)})
    )
    n.run_msgpack_garbage = _run_dir(root, "run_msgpack_garbage", json.dumps(cfg), b"\xc1\xc1 not msgpack", ".msgpack")
    n.run_msgpack_other = _run_dir(
        root, "run_msgpack_other", json.dumps(cfg), flax.serialization.msgpack_serialize({"step": 1}), ".msgpack"
    )
    n.run_ok = _run_dir(root, "run_ok", json.dumps(cfg), good_ckpt)
    # policies
    (root / "text.onnx").write_text("I am a policy\n")
    (root / "empty.onnx").write_bytes(b"")
    (root / "truncated.onnx").write_bytes(_tiny_onnx()[:40])
    # a plain file where a directory is expected
    (root / "file").write_text("x")
    (root / "dir.npz").mkdir()
    return n


def _tiny_onnx() -> bytes:
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, 4])
    y = helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, 4])
    graph = helper.make_graph([helper.make_node("Identity", ["obs"], ["actions"])], "g", [x], [y])
    return helper.make_model(graph).SerializeToString() * 3


@dataclass(frozen=True)
class Case:
    kind: str
    name: str
    argv: Callable[[SimpleNamespace, Path], list]
    needles: tuple[str, ...]


def C(kind: str, name: str, argv, *needles: str) -> Case:
    return Case(kind, name, argv, needles)


def _retarget(src, out, *extra):
    return ["retarget", src, "--out", out / "g1.npz", "--quiet", *extra]


def _train(task, out, *extra):
    return ["train", task, "--out", out / "run", *extra]


def _metrics(f, out, *extra):
    return ["metrics", f.human, f.human, *extra]


def _scene(f, out, *extra):
    return ["scene", BOXES, "--out", out / "scene", *extra]


def _view(f, out, *extra, motion=None):
    return ["view", motion or f.g1, "--video", out / "v.mp4", *extra]


def _task_case(name, *needles):
    return C(
        "schema", f"task_{name}", lambda f, o: _train(f.root / f"task_{name}.toml", o), f"task_{name}.toml", *needles
    )


def _map_case(name, *needles):
    return C(
        "schema",
        f"map_{name}",
        lambda f, o: _retarget(f.human, o, "--skeleton", f.root / f"map_{name}.toml"),
        f"map_{name}.toml",
        *needles,
    )


def _eval_set_case(name, setting, *needles):
    return C("schema", f"eval_set_{name}", lambda f, o: ["eval", f.run_ok, "--set", setting], *needles)


def _option(name, argv, option, *needles):
    return C("option", name, argv, f"argument {option}", "expected", *needles)


CASES = [
    # ---- schema: unknown keys with a suggestion, wrong types and ranges
    _task_case("typo_top", "nmae", "did you mean `name`?"),
    _task_case("typo_motion", "motion.refrence", "did you mean `reference`?"),
    _task_case("typo_terrain", "terrain.mseh", "did you mean `mesh`?"),
    _task_case("reference_int", "motion.reference", "expected a string"),
    _task_case("seed_str", "'seed'", "expected an integer"),
    _task_case("scale_typo", "terrain.scale", "did you mean `scaled`?"),
    _task_case("env_typo", "env.heigth_scan", "did you mean `height_scan`?"),
    _task_case("obs_unknown", "env.observations", "unknown term 'base_height'", "registered: base_ang_vel_b"),
    _task_case("obs_not_names", "env.observations", "expected a non-empty list of names"),
    _task_case("reward_unknown", "env.rewards.terms", "unknown term 'stay_alive'"),
    _task_case("ppo_str", "ppo.num_envs", "expected an integer"),
    _task_case("ppo_zero", "ppo.num_envs", ">= 1"),
    _task_case("reward_str", "env.rewards.body_pos", "expected a number"),
    _task_case("hidden_int", "ppo.policy_hidden", "expected a list of integers"),
    _task_case("kp_short", "env.hardware.kp_scale", "expected a list of 2 numbers"),
    _task_case("no_motion", "motion", "required"),
    _task_case("not_toml", "not valid TOML"),
    _task_case("margin_neg", "terrain.pair_margin_m", ">= 0"),
    _task_case("threads_zero", "env.native_threads", "expected a thread count >= 1, got 0"),
    _task_case("warp_size_native", "env.warp_contacts_per_env", "physics = 'native' cannot honour it"),
    _task_case("physics_typo", "env.physics", "expected 'auto' or one of jax, warp, native, got 'mujoco'"),
    _task_case("window_reversed", "motion.window_s", "0 <= start < end"),
    _task_case("window_past_end", "motion.window_s", "after the clip's last frame (10 s)"),
    C("schema", "task_missing", lambda f, o: _train(f.root / "nope.toml", o), "nope.toml", "not found"),
    C(
        "schema",
        "set_typo",
        lambda f, o: _train(FLAT_TASK, o, "--set", "ppo.num_envz=8"),
        "--set",
        "did you mean `num_envs`?",
    ),
    C(
        "schema",
        "set_section",
        lambda f, o: _train(FLAT_TASK, o, "--set", "ppo_.num_envs=8"),
        "--set",
        "did you mean `ppo`?",
    ),
    C(
        "schema",
        "set_first_frame_share",
        lambda f, o: _train(FLAT_TASK, o, "--set", "env.sampling.first_frame_share=1.5"),
        "env.sampling.first_frame_share",
        "expected a share in [0, 1], got 1.5",
    ),
    _map_case("typo_top", "bodys", "did you mean `bodies`?"),
    _map_case("typo_source", "source.joint_name", "did you mean `joint_names`?"),
    _map_case("typo_body", "bodies[0].pos_wieght", "did you mean `pos_weight`?"),
    _map_case("weight_str", "bodies[0].pos_weight", "expected a number"),
    _map_case("weight_neg", "bodies[0].pos_weight", ">= 0"),
    _map_case("offset_scalar", "bodies[0].offset_m", "expected a list of 3 numbers"),
    _map_case("frame_typo", "bodies[0].frame", "did you mean `pelvis`?"),
    _map_case("landmark_typo", "landmarks.left_hipp", "did you mean `left_hip`?"),
    _map_case("fps_zero", "source.fps", "> 0"),
    _map_case("human_int", "bodies[0].human", "a string or a list of strings"),
    _map_case("unit_typo", "source.unit", "expected one of"),
    C(
        "schema",
        "skeleton_name",
        lambda f, o: _retarget(f.human, o, "--skeleton", "holosoma"),
        "--skeleton",
        "did you mean `holosoma_mocap`?",
    ),
    C(
        "schema",
        "joints_typo_top",
        lambda f, o: _metrics(f, o, "--joints", f.root / "joints_typo_top.toml"),
        "joints_typo_top.toml",
        "did you mean `joints`?",
    ),
    C(
        "schema",
        "joints_typo_roles",
        lambda f, o: _metrics(f, o, "--joints", f.root / "joints_typo_roles.toml"),
        "roles.left_hp",
        "did you mean `left_hip`?",
    ),
    C(
        "schema",
        "joints_value_int",
        lambda f, o: _metrics(f, o, "--joints", f.root / "joints_value_int.toml"),
        "joints.Hips",
        "expected a string",
    ),
    C(
        "schema",
        "joints_empty",
        lambda f, o: _metrics(f, o, "--joints", f.root / "joints_empty.toml"),
        "joints_empty.toml",
        "joints",
        "required",
    ),
    C("schema", "config_typo", lambda f, o: ["eval", f.run_typo_cfg], "config.json", "did you mean `task`?"),
    C("schema", "config_ppo_typo", lambda f, o: ["eval", f.run_ppo_typo], "config.json", "ppo.num_envz"),
    C(
        "schema",
        "config_no_task_path",
        lambda f, o: ["eval", f.run_no_task_path],
        "config.json",
        "task.path",
        "required",
    ),
    # ---- corrupt or empty files
    C("corrupt", "empty_npy", lambda f, o: _retarget(f.root / "empty.npy", o), "empty.npy", "empty file"),
    C(
        "corrupt",
        "truncated_npy",
        lambda f, o: _retarget(f.root / "truncated.npy", o),
        "truncated.npy",
        "corrupt or truncated",
    ),
    C("corrupt", "text_npy", lambda f, o: _retarget(f.root / "text.npy", o), "text.npy", "not a .npy file"),
    C("corrupt", "empty_npz", lambda f, o: _retarget(f.root / "empty.npz", o), "empty.npz", "empty file"),
    C(
        "corrupt",
        "truncated_npz",
        lambda f, o: _retarget(f.root / "truncated.npz", o),
        "truncated.npz",
        "corrupt or truncated",
    ),
    C("corrupt", "empty_bvh", lambda f, o: _retarget(f.root / "empty.bvh", o), "empty.bvh", "not a BVH"),
    C("corrupt", "view_empty_npz", lambda f, o: _view(f, o, motion=f.root / "empty.npz"), "empty.npz", "empty file"),
    C(
        "corrupt",
        "view_truncated_npz",
        lambda f, o: _view(f, o, motion=f.root / "truncated.npz"),
        "truncated.npz",
        "corrupt or truncated",
    ),
    C(
        "corrupt",
        "metrics_empty_gt",
        lambda f, o: ["metrics", f.human, f.root / "empty.npy"],
        "empty.npy",
        "empty file",
    ),
    C("corrupt", "config_empty", lambda f, o: ["eval", f.run_empty_cfg], "config.json", "empty file"),
    C("corrupt", "config_garbage", lambda f, o: ["eval", f.run_garbage_cfg], "config.json", "not valid JSON"),
    C("corrupt", "config_list", lambda f, o: ["eval", f.run_list_cfg], "config.json", "expected a JSON object"),
    C(
        "corrupt",
        "ckpt_truncated",
        lambda f, o: ["eval", f.run_trunc_ckpt],
        "step_000000000001.pkl",
        "corrupt or truncated checkpoint",
    ),
    C(
        "corrupt",
        "ckpt_garbage",
        lambda f, o: ["eval", f.run_garbage_ckpt],
        "step_000000000001.pkl",
        "corrupt or truncated checkpoint",
    ),
    C("corrupt", "ckpt_empty", lambda f, o: ["eval", f.run_empty_ckpt], "step_000000000001.pkl", "empty file"),
    C(
        "corrupt",
        "ckpt_not_dict",
        lambda f, o: ["eval", f.run_list_ckpt],
        "step_000000000001.pkl",
        "not an egohtr-rl checkpoint",
    ),
    C("corrupt", "ckpt_missing", lambda f, o: ["eval", f.run_no_ckpt], "run_no_ckpt", "no checkpoint"),
    C(
        "corrupt",
        "ckpt_runs_code",
        lambda f, o: ["eval", f.run_code_ckpt],
        "step_000000000001.pkl",
        "refusing to load",
        "system",
    ),
    C(
        "corrupt",
        "export_ckpt_runs_code",
        lambda f, o: ["export", f.run_code_ckpt, "--out", o / "p.onnx"],
        "refusing to load",
    ),
    C(
        "corrupt",
        "ckpt_msgpack_garbage",
        lambda f, o: ["eval", f.run_msgpack_garbage],
        "step_000000000001.msgpack",
        "corrupt or truncated checkpoint",
    ),
    C(
        "corrupt",
        "ckpt_msgpack_other",
        lambda f, o: ["eval", f.run_msgpack_other],
        "step_000000000001.msgpack",
        "field 'format'",
        "egohtr-rl checkpoint 1",
    ),
    C(
        "corrupt",
        "export_ckpt_truncated",
        lambda f, o: ["export", f.run_trunc_ckpt, "--out", o / "p.onnx"],
        "step_000000000001.pkl",
        "corrupt",
    ),
    C(
        "corrupt",
        "onnx_text",
        lambda f, o: ["play", f.root / "text.onnx", "--task", FLAT_TASK],
        "text.onnx",
        "not a readable ONNX",
    ),
    C(
        "corrupt",
        "onnx_truncated",
        lambda f, o: ["play", f.root / "truncated.onnx", "--task", FLAT_TASK],
        "truncated.onnx",
        "ONNX",
    ),
    C(
        "corrupt",
        "onnx_empty",
        lambda f, o: ["play", f.root / "empty.onnx", "--task", FLAT_TASK],
        "empty.onnx",
        "empty file",
    ),
    C(
        "corrupt",
        "transform_empty",
        lambda f, o: _scene(f, o, "--transform", f.root / "empty.txt"),
        "empty.txt",
        "empty file",
    ),
    C(
        "corrupt",
        "transform_garbage",
        lambda f, o: _scene(f, o, "--transform", f.root / "garbage.txt"),
        "garbage.txt",
        "cannot read transform",
    ),
    C("corrupt", "transform_3x3", lambda f, o: _scene(f, o, "--transform", f.root / "t3x3.npy"), "t3x3.npy", "4x4"),
    C("corrupt", "mesh_empty", lambda f, o: ["scene", f.root / "empty.obj", "--out", o / "scene"], "empty.obj", "mesh"),
    C(
        "corrupt",
        "terrain_empty",
        lambda f, o: _retarget(f.human, o, "--terrain", f.root / "empty.obj"),
        "empty.obj",
        "mesh",
    ),
    # ---- the wrong kind of file
    C("kind", "retarget_g1", lambda f, o: _retarget(f.g1, o), "flat_cmu_01_01_g1.npz", "G1 motion npz", "`view`"),
    C(
        "kind",
        "view_human",
        lambda f, o: _view(f, o, motion=f.human),
        "human.npy",
        "human joint positions",
        "retarget it first",
    ),
    C("kind", "view_bvh", lambda f, o: _view(f, o, motion=f.bvh), "walk.bvh", "BVH file", "retarget it first"),
    C(
        "kind",
        "view_smplx",
        lambda f, o: _view(f, o, motion=f.root / "smplx.npz"),
        "smplx.npz",
        "SMPL-X",
        "`view` takes a G1 motion npz",
    ),
    C(
        "kind",
        "scene_motion_human",
        lambda f, o: _scene(f, o, "--motion", f.human),
        "human.npy",
        "`scene --motion` takes a G1 motion npz",
    ),
    C("kind", "retarget_mesh", lambda f, o: _retarget(BOXES, o), "climb_boxes.obj", "unsupported input"),
    C("kind", "train_npz_as_task", lambda f, o: _train(f.g1, o), "flat_cmu_01_01_g1.npz", "not a text file"),
    C(
        "kind",
        "scene_npy_as_mesh",
        lambda f, o: ["scene", f.human, "--out", o / "scene"],
        "human.npy",
        "unsupported mesh format",
    ),
    C("kind", "eval_file_as_run", lambda f, o: ["eval", f.root / "file"], "file", "expected a run directory"),
    # ---- numeric options, checked at parse time
    _option(
        "human_height_negative", lambda f, o: _retarget(f.human, o, "--human-height", "-1"), "--human-height", "'-1'"
    ),
    _option("human_height_zero", lambda f, o: _retarget(f.human, o, "--human-height", "0"), "--human-height"),
    _option("out_fps_zero", lambda f, o: _retarget(f.human, o, "--out-fps", "0"), "--out-fps", "> 0"),
    _option("out_fps_nan", lambda f, o: _retarget(f.human, o, "--out-fps", "nan"), "--out-fps"),
    _option("fps_negative", lambda f, o: _retarget(f.human, o, "--fps", "-5"), "--fps"),
    _option("heading_nan", lambda f, o: _retarget(f.human, o, "--heading-deg", "nan"), "--heading-deg"),
    _option("heading_inf", lambda f, o: _retarget(f.human, o, "--heading-deg", "inf"), "--heading-deg"),
    _option("resolution_zero", lambda f, o: _scene(f, o, "--resolution", "0"), "--resolution"),
    _option("resolution_negative", lambda f, o: _scene(f, o, "--resolution", "-0.1"), "--resolution"),
    _option("max_hulls_zero", lambda f, o: _scene(f, o, "--max-hulls", "0"), "--max-hulls"),
    _option("threshold_zero", lambda f, o: _scene(f, o, "--threshold", "0"), "--threshold"),
    _option("segment_frames_zero", lambda f, o: _metrics(f, o, "--segment-frames", "0"), "--segment-frames"),
    _option(
        "segment_frames_float", lambda f, o: _metrics(f, o, "--segment-frames", "1.5"), "--segment-frames", "an integer"
    ),
    _option("lag_search_negative", lambda f, o: _metrics(f, o, "--lag-search", "-1"), "--lag-search"),
    _option("video_fps_zero", lambda f, o: _view(f, o, "--video-fps", "0"), "--video-fps"),
    _option("width_zero", lambda f, o: _view(f, o, "--width", "0"), "--width"),
    _option("width_huge", lambda f, o: _view(f, o, "--width", "20000"), "--width", "<= 4096"),
    _option("height_text", lambda f, o: _view(f, o, "--height", "abc"), "--height"),
    _eval_set_case("ppo", "ppo.num_envs=4", "--set", "expected one of ['env']"),
    _eval_set_case("typo", "env.terminations.foot_pos=0", "env.terminations.foot_pos", "did you mean `foot_pos_xy_m`?"),
    _eval_set_case("observation", "env.height_scan=false", "env.height_scan", "changes what the policy observes"),
    # the hardware variant hides the base velocity from the actor: another observation layout
    _eval_set_case("hardware", "env.hardware.enabled=true", "env.hardware.enabled", "changes what the policy observes"),
    _eval_set_case("no_value", "env.terminations", "--set", "section.key=value"),
    _option("eval_envs_zero", lambda f, o: ["eval", f.run_ok, "--envs", "0"], "--envs", ">= 2"),
    _option("eval_envs_one", lambda f, o: ["eval", f.run_ok, "--envs", "1"], "--envs"),
    _option("train_steps_zero", lambda f, o: _train(FLAT_TASK, o, "--steps", "0"), "--steps"),
    _option("train_num_envs_negative", lambda f, o: _train(FLAT_TASK, o, "--num-envs", "-4"), "--num-envs"),
    _option(
        "ablate_sigmas_negative",
        lambda f, o: ["ablate", "root-noise", "--task", FLAT_TASK, "--sigmas", "0,-1"],
        "--sigmas",
    ),
    _option(
        "ablate_seeds_zero", lambda f, o: ["ablate", "contact-reward", "--task", FLAT_TASK, "--seeds", "0"], "--seeds"
    ),
    _option(
        "ablate_corr_time_zero",
        lambda f, o: ["ablate", "root-noise", "--task", FLAT_TASK, "--corr-time", "0"],
        "--corr-time",
    ),
    # ---- outputs that cannot be written
    C(
        "output",
        "retarget_unwritable",
        lambda f, o: ["retarget", f.human, "--out", UNWRITABLE / "g1.npz"],
        "--out",
        "cannot write in",
    ),
    C(
        "output",
        "retarget_under_file",
        lambda f, o: ["retarget", f.human, "--out", f.root / "file" / "g1.npz"],
        "--out",
        "is a file, not a directory",
    ),
    C(
        "output",
        "retarget_out_is_dir",
        lambda f, o: ["retarget", f.human, "--out", f.root / "dir.npz"],
        "--out",
        "is a directory",
    ),
    C(
        "output",
        "retarget_csv_under_file",
        lambda f, o: _retarget(f.human, o, "--csv", f.root / "file" / "g1.csv"),
        "--csv",
        "is a file, not a directory",
    ),
    C(
        "output",
        "retarget_csv_unwritable",
        lambda f, o: _retarget(f.human, o, "--csv", UNWRITABLE / "g1.csv"),
        "--csv",
        "cannot write in",
    ),
    C(
        "output",
        "retarget_out_suffix",
        lambda f, o: ["retarget", f.human, "--out", o / "g1.csv"],
        "--out",
        "expected a .npz path",
    ),
    C(
        "output",
        "scene_out_is_file",
        lambda f, o: ["scene", BOXES, "--out", f.root / "file"],
        "--out",
        "is an existing file",
    ),
    C(
        "output",
        "scene_out_under_file",
        lambda f, o: ["scene", BOXES, "--out", f.root / "file" / "scene"],
        "--out",
        "is a file, not a directory",
    ),
    C(
        "output",
        "scene_out_unwritable",
        lambda f, o: ["scene", BOXES, "--out", UNWRITABLE / "scene"],
        "--out",
        "cannot write in",
    ),
    C(
        "output",
        "metrics_out_under_file",
        lambda f, o: _metrics(f, o, "--out", f.root / "file" / "r.json"),
        "--out",
        "is a file, not a directory",
    ),
    C(
        "output",
        "metrics_out_suffix",
        lambda f, o: _metrics(f, o, "--out", o / "r.txt"),
        "--out",
        "expected a .json path",
    ),
    C(
        "output",
        "view_video_under_file",
        lambda f, o: ["view", f.g1, "--video", f.root / "file" / "v.mp4"],
        "--video",
        "is a file, not a directory",
    ),
    C(
        "output",
        "view_video_suffix",
        lambda f, o: ["view", f.g1, "--video", o / "v.avi"],
        "--video",
        "expected a .mp4 path",
    ),
    C(
        "output",
        "export_out_under_file",
        lambda f, o: ["export", f.run_ok, "--out", f.root / "file" / "p.onnx"],
        "--out",
        "is a file, not a directory",
    ),
    C(
        "output",
        "train_out_is_file",
        lambda f, o: ["train", FLAT_TASK, "--out", f.root / "file"],
        "--out",
        "is an existing file",
    ),
    C(
        "output",
        "eval_video_under_file",
        lambda f, o: ["eval", f.run_ok, "--video", f.root / "file" / "v.mp4"],
        "--video",
        "is a file, not a directory",
    ),
    C(
        "output",
        "play_video_suffix",
        lambda f, o: ["play", f.root / "text.onnx", "--task", FLAT_TASK, "--video", o / "v.gif"],
        "--video",
        "expected a .mp4 path",
    ),
    # ---- degenerate inputs
    C(
        "degenerate",
        "metrics_one_frame",
        lambda f, o: ["metrics", f.root / "g1_one_frame.npz", f.root / "g1_one_frame.npz"],
        "g1_one_frame.npz",
        "only 1 frame(s)",
    ),
    C(
        "degenerate",
        "metrics_three_frames",
        lambda f, o: ["metrics", f.root / "g1_three_frames.npz", f.root / "g1_three_frames.npz", "--out", o / "r.json"],
        "g1_three_frames.npz",
        "at least 4",
    ),
    C(
        "degenerate",
        "retarget_one_frame_bvh",
        lambda f, o: _retarget(f.root / "one.bvh", o, "--skeleton", "cmu_bvh"),
        "one.bvh",
        "at least 2 frames",
    ),
]


@pytest.fixture(scope="module", autouse=True)
def _one_frame_bvh(f):
    write_bvh(f.root / "one.bvh", BVH_HIERARCHY, np.zeros((1, 12)))


def _snapshot(root: Path) -> dict:
    """Every path under ``root``, hidden ones included; files with size and modification time."""
    return {
        str(p.relative_to(root)): None if p.is_dir() else (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
    }


def test_every_class_has_cases():
    counts = {
        k: sum(c.kind == k for c in CASES) for k in ("schema", "corrupt", "kind", "option", "output", "degenerate")
    }
    assert len(CASES) >= 60 and min(counts.values()) >= 3, counts
    assert len({c.name for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[f"{c.kind}-{c.name}" for c in CASES])
def test_bad_input(case, f, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    inputs_before = _snapshot(f.root)
    argv = [str(a) for a in case.argv(f, out)]
    code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, captured.err
    assert len(lines) == 1, captured.err
    assert "Traceback" not in captured.out + captured.err
    assert lines[0].startswith(f"egohtr-rl {argv[0]}"), lines[0]
    for needle in case.needles:
        assert needle in lines[0], lines[0]
    assert list(out.iterdir()) == [] and _snapshot(f.root) == inputs_before


def test_fill_nan_interpolates_bvh_frames(f):
    from egohtr_rl.errors import InputError
    from egohtr_rl.motion.load import LoadOptions, load_human
    from egohtr_rl.motion.skeleton_map import load_skeleton_map

    frames = np.zeros((5, 12))
    frames[:, 1] = np.arange(5.0)  # root rises 1 unit per frame
    frames[2, 1] = np.nan
    src = write_bvh(f.root.parent / "nan.bvh", BVH_HIERARCHY, frames)
    smap = load_skeleton_map("cmu_bvh")
    with pytest.raises(InputError, match="--fill-nan"):
        load_human(src, smap, LoadOptions(unit="cm"))
    motion = load_human(src, smap, LoadOptions(unit="cm", fill_nan=True))
    np.testing.assert_allclose(motion.pos_w[:, 0, 2], np.arange(5.0) * 0.01)  # y-up cm -> z metres, frame 2 filled


def test_missing_renderer_is_named(f, tmp_path):
    """``view`` with MUJOCO_GL=osmesa where OSMesa is missing says which renderer and how to get it."""
    import ctypes.util

    if ctypes.util.find_library("OSMesa"):
        pytest.skip("OSMesa is installed here")
    env = os.environ | {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    video = tmp_path / "v.mp4"
    done = subprocess.run(
        cli("view", str(f.g1), "--video", str(video)),
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [done.stderr.strip()] and "Traceback" not in done.stderr
    assert "MUJOCO_GL=osmesa: the offscreen renderer cannot start" in done.stderr and "libosmesa6" in done.stderr
    assert not video.exists()


def test_switched_off_renderer_says_video_needs_egl_or_osmesa(f, tmp_path, capsys, monkeypatch):
    from egohtr_rl.cli import main

    monkeypatch.setenv("MUJOCO_GL", "disable")
    video = tmp_path / "v.mp4"
    assert main(["view", str(f.g1), "--video", str(video)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("egohtr-rl view: error: MUJOCO_GL=disable: rendering is switched off; video needs")
    assert "apt install libegl1" in err and "libosmesa6" in err and "AttributeError" not in err and not video.exists()
