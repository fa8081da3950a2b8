#!/usr/bin/env python3
"""mjlab, the peer that issue 55 measures against, staged, run and read beside egohtr-rl.

mjlab (https://github.com/mujocolab/mjlab, Apache-2.0) trains G1 motion tracking with MuJoCo Warp and
rsl_rl in PyTorch. It is never a dependency of this project: it runs in a process of its own, from a
site directory of its own, so that its MuJoCo (3.11) never meets ours (4.0).

    python benchmarks/peers/mjlab.py pack OUT_DIR            # here: its wheels -> OUT_DIR/mjlab_site.tar.xz
    python benchmarks/peers/mjlab.py motion TASK OUT.npz     # a task's reference in mjlab's motion format
    python benchmarks/peers/mjlab.py train --site DIR --motion OUT.npz --envs 4096 --iterations N --log LOG
        [--save-interval K] [--mjlab-arg=--gpu-ids=None ...]
    python benchmarks/peers/mjlab.py parse LOG [--json OUT]  # its per-iteration figures from its own log
    python benchmarks/peers/mjlab.py evaluate --onnx RUN.onnx --motion OUT.npz --mjlab-src SITE [--json OUT]

``pack`` needs the package index (this machine), ``train`` the GPU machine, where PyTorch is installed
and warp-lang is staged by ``benchmarks/stage_warp.sh``; ``train --warp-from SITE`` links that site's
``warp`` package into mjlab's site (no second copy travels). ``parse`` reads what rsl_rl prints after
each iteration (rsl_rl 5.4.2, ``rsl_rl/utils/logger.py``): the env steps so far, the steps per second,
the collection and learning times, the mean reward and episode length, and the elapsed time.

``evaluate`` (``mjlab_eval.py`` beside this file) replays the ONNX policy that mjlab's training
writes (``LOG_ROOT/g1_tracking/RUN/RUN.onnx``) in plain MuJoCo, on mjlab's own G1 model read from SITE
(pack's site or the unpacked wheel; mjlab is not imported), from the clip's first frame: N episodes
with this project's reset noise and one without, failing on this project's terminations. It prints
and writes what ``egohtr-rl eval`` reports for the project's own policies: the success rate, the body
error (mm), the mean episode fraction, the terminations, each episode's end (``--trials N``, default
64; ``--seed``; ``--task TASK``: that task's reset noise and terminations; ``--mjlab-obs-noise``: mjlab's
own actor noise on top). It runs on any machine with this project installed (CPU: ~1.2 ms a step).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import zipfile
from pathlib import Path

import numpy as np

MJLAB_VERSION = "1.6.0"
TASK_ID = "Mjlab-Tracking-Flat-Unitree-G1"
# mjlab 1.6.0's G1 (mjlab/asset_zoo/robots/unitree_g1/xmls/g1.xml): its joints and bodies in model
# order; its motion loader indexes the npz's body axis by this order
LEG = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
ARM = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll", "wrist_pitch", "wrist_yaw")


def _both_sides(parts: tuple[str, ...], suffix: str) -> tuple[str, ...]:
    return tuple(f"{side}_{part}_{suffix}" for side in ("left", "right") for part in parts)


WAIST_JOINTS = ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint")
G1_JOINTS = _both_sides(LEG, "joint") + WAIST_JOINTS + _both_sides(ARM, "joint")
G1_BODIES = (
    ("pelvis",)
    + _both_sides(LEG, "link")
    + ("waist_yaw_link", "waist_roll_link", "torso_link")
    + _both_sides(ARM, "link")
)
CONTROL_FPS = 50.0  # mjlab's tracking task: 5 ms physics steps, decimation 4
MOTION_ARRAYS = ("joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w")
# what mjlab 1.6.0 needs beyond what the GPU machine has (PyTorch, NumPy, SciPy, ONNX, imageio, tqdm);
# pack resolves their dependencies with pip and leaves out those the machine has
REQUIREMENTS = (f"mjlab=={MJLAB_VERSION}",)
ON_THE_DEVICE = (
    "torch",
    "numpy",
    "scipy",
    "onnx",
    "onnxruntime",
    "imageio",
    "tqdm",
    "matplotlib",
    "jax",
    "jaxlib",
    "warp-lang",
    "triton",
    "setuptools",
    "sympy",
    "networkx",
    "jinja2",
    "markupsafe",
    "filelock",
    "fsspec",
    "typing-extensions",
    "mpmath",
    "pillow",
    "packaging",
)


class PeerError(ValueError):
    """Bad input to the harness, naming the file and what was expected."""


def motion_arrays(reference: dict, source: str) -> dict[str, np.ndarray]:
    """A BeyondMimic npz's arrays (``joint_names``, ``body_names``, ``fps`` and the six motion arrays)
    in mjlab's G1 joint and body order, by name, at mjlab's control rate."""
    for key in ("fps", "joint_names", "body_names", *MOTION_ARRAYS):
        if key not in reference:
            raise PeerError(f"{source}: {key}: missing (a BeyondMimic npz names its joints and bodies)")
    fps = float(np.asarray(reference["fps"]).reshape(-1)[0])
    if abs(fps - CONTROL_FPS) > 1e-6:
        raise PeerError(
            f"{source}: fps: mjlab's tracking task reads one frame per 0.02 s control step, expected 50, got {fps:g}"
        )
    joints = [str(n) for n in reference["joint_names"]]
    bodies = [str(n) for n in reference["body_names"]]
    for field, have, want in (("joint_names", joints, G1_JOINTS), ("body_names", bodies, G1_BODIES)):
        missing = [n for n in want if n not in have]
        if missing:
            raise PeerError(f"{source}: {field}: mjlab's G1 needs {', '.join(missing)}")
    j = [joints.index(n) for n in G1_JOINTS]
    b = [bodies.index(n) for n in G1_BODIES]
    out = {k: np.asarray(reference[k], np.float32)[:, j] for k in ("joint_pos", "joint_vel")}
    out |= {k: np.asarray(reference[k], np.float32)[:, b] for k in MOTION_ARRAYS[2:]}
    out["fps"] = np.array([CONTROL_FPS], np.float32)
    return out


def write_motion(task: Path, out: Path) -> Path:
    """The clip that the task's env tracks (its reference, cut to its window) in mjlab's format."""
    from egohtr_rl.atomic import atomic_open
    from egohtr_rl.tasks import load_task, task_motion

    motion = task_motion(load_task(task))
    reference = {k: getattr(motion, k) for k in ("fps", "joint_names", "body_names", *MOTION_ARRAYS)}
    arrays = motion_arrays(reference, str(task))
    with atomic_open(out, "wb") as f:
        np.savez(f, **arrays)
    return out


ITERATION = re.compile(r"Learning iteration (\d+)/(\d+)")
FIELDS = {
    "Total steps:": "env_steps",
    "Steps per second:": "steps_per_s",
    "Collection time:": "collection_s",
    "Learning time:": "learning_s",
    "Mean reward:": "mean_reward",
    "Mean episode length:": "mean_episode_length",
    "Iteration time:": "iteration_s",
    "Time elapsed:": "elapsed_s",
}


def _number(text: str) -> float:
    text = text.strip().rstrip("s").strip()
    if ":" in text:  # datetime.timedelta, as H:MM:SS or "1 day, H:MM:SS"
        days = 0
        if "day" in text:
            d, text = text.split(",", 1)
            days = int(d.split()[0])
        h, m, s = (float(x) for x in text.strip().split(":"))
        return days * 86400 + h * 3600 + m * 60 + s
    return float(text)


def parse_log(text: str) -> list[dict]:
    """One row per rsl_rl iteration block in ``text`` (its console log, colour codes and all)."""
    rows: list[dict] = []
    for line in re.sub(r"\x1b\[[0-9;]*m", "", text).splitlines():
        m = ITERATION.search(line)
        if m:
            rows.append({"iteration": int(m.group(1)), "iterations": int(m.group(2))})
            continue
        if not rows:
            continue
        stripped = line.strip()
        for label, key in FIELDS.items():
            if stripped.startswith(label):
                rows[-1][key] = _number(stripped[len(label) :])
                break
        else:
            if stripped.startswith("Metrics/") and ":" in stripped:
                name, value = stripped.rsplit(":", 1)
                try:
                    rows[-1][name.strip()] = float(value)
                except ValueError:
                    pass
    return rows


# versions held to what the GPU machine's packages take: torchvision 0.26 is the one built for its
# PyTorch 2.11 (later torchvisions need a later torch)
CONSTRAINTS = {"torchvision": "<0.27"}
# large files a tracking run never opens, left out of the site (the parts must fit 64 MiB calls):
# ffmpeg (videos: none recorded), W&B's service binaries (the run logs to tensorboard; wandb is only
# imported), jedi's type stubs (IPython's completion)
STRIP = ("imageio_ffmpeg/binaries/ffmpeg-*", "wandb/bin/*", "jedi/third_party/typeshed")
PLATFORM = ["--python-version", "3.12", "--implementation", "cp", "--only-binary=:all:"] + [
    f"--platform={p}" for p in ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64", "any")
]
# the GPU machine's interpreter, for the requirements' environment markers
DEVICE_MARKERS = {"python_version": "3.12", "python_full_version": "3.12.0", "sys_platform": "linux"}
DEVICE_MARKERS |= {"platform_system": "Linux", "platform_machine": "x86_64", "implementation_name": "cpython"}
DEVICE_MARKERS |= {"os_name": "posix", "platform_python_implementation": "CPython", "extra": ""}


def wheel_requirements(wheel: Path) -> list:
    """The requirements a wheel's METADATA declares for the GPU machine (no extras)."""
    from packaging.requirements import Requirement

    with zipfile.ZipFile(wheel) as z:
        meta = next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))
        lines = z.read(meta).decode().splitlines()
    reqs = [Requirement(line.split(":", 1)[1].strip()) for line in lines if line.startswith("Requires-Dist:")]
    return [r for r in reqs if r.marker is None or r.marker.evaluate(DEVICE_MARKERS)]


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def pack(out_dir: Path) -> Path:
    """mjlab and what it needs beyond the GPU machine's packages, as cp312 manylinux wheels unpacked into
    one site, archived at ``out_dir/mjlab_site.tar.xz`` with ``versions.json`` beside it. Dependencies
    are followed wheel by wheel (each downloaded without its own); a later requirement that the version
    already taken does not meet is an error."""
    from packaging.requirements import Requirement
    from packaging.specifiers import SpecifierSet
    from packaging.utils import parse_wheel_filename

    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        wheels = Path(tmp) / "wheels"
        taken: dict[str, tuple[str, Path]] = {}  # name -> (version, wheel)
        skipped: set[str] = set()
        todo = [Requirement(r) for r in REQUIREMENTS]
        while todo:
            req = todo.pop(0)
            name = _canonical(req.name)
            if name in ON_THE_DEVICE or name.startswith(("nvidia-", "cuda-")):
                skipped.add(name)
                continue
            if name in taken:
                if not req.specifier.contains(taken[name][0], prereleases=True):
                    raise PeerError(f"{req}: conflicts with {name}=={taken[name][0]} taken for another requirement")
                continue
            before = set(wheels.glob("*.whl")) if wheels.exists() else set()
            specifier = req.specifier & SpecifierSet(CONSTRAINTS.get(name, ""))
            spec = f"{req.name}{specifier}"
            cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "-d", str(wheels), *PLATFORM, spec]
            subprocess.run(cmd, check=True, stderr=subprocess.DEVNULL)
            new = [w for w in wheels.glob("*.whl") if w not in before]
            wheel = next(w for w in wheels.glob("*.whl") if _canonical(parse_wheel_filename(w.name)[0]) == name)
            taken[name] = (str(parse_wheel_filename(wheel.name)[1]), wheel)
            if new:
                todo.extend(wheel_requirements(wheel))
        site = Path(tmp) / "site"
        for _, wheel in sorted(taken.values()):
            with zipfile.ZipFile(wheel) as z:
                z.extractall(site)
        for pattern in STRIP:
            for path in site.glob(pattern):
                shutil.rmtree(path) if path.is_dir() else path.unlink()
        archive = out_dir / "mjlab_site.tar.xz"
        part = archive.with_suffix(".xz.part")
        with tarfile.open(part, "w:xz") as tar:
            tar.add(site, arcname=".")
        os.replace(part, archive)
    pins = sorted(f"{n}=={v}" for n, (v, _) in taken.items())
    (out_dir / "versions.json").write_text(
        json.dumps({"packages": pins, "left_to_the_device": sorted(skipped)}, indent=1)
    )
    return archive


def train_environment(site: Path, environ: dict[str, str]) -> dict[str, str]:
    """The environment of mjlab's training process: its own site alone on the path, EGL rendering, and
    an ffmpeg for imageio-ffmpeg to name. `import mjlab` asks for one (mjlab/__init__.py,
    _configure_mediapy) and `pack` strips the bundled binary (STRIP); a named exe is returned untested
    (imageio_ffmpeg/_utils.py), and a tracking run never writes a video. The first H100 run, on
    2026-12-24, stopped at that import."""
    env = dict(environ, PYTHONPATH=str(site), MUJOCO_GL=environ.get("MUJOCO_GL", "egl"))
    env.setdefault("IMAGEIO_FFMPEG_EXE", shutil.which("ffmpeg", path=environ.get("PATH")) or "/bin/false")
    return env


def train_command(
    site: Path, motion: Path, envs: int, iterations: int, seed: int, log_root: Path, save_interval: int | None = None
) -> list[str]:
    """mjlab's own training script on ``motion`` with its task defaults, logging to tensorboard (the
    GPU machine reaches no W&B). ``save_interval``: iterations between checkpoints, each of which
    mjlab's tracking runner also exports as ``RUN.onnx`` (its default: 500)."""
    save = [] if save_interval is None else [f"--agent.save-interval={save_interval}"]
    return [
        sys.executable,
        "-m",
        "mjlab.scripts.train",
        TASK_ID,
        f"--env.commands.motion.motion-file={motion}",
        f"--env.scene.num-envs={envs}",
        f"--agent.max-iterations={iterations}",
        f"--agent.seed={seed}",
        "--agent.logger=tensorboard",
        f"--log-root={log_root}",
        *save,
    ]


def _evaluation():
    """benchmarks/peers/mjlab_eval.py, the shared evaluation (loaded by path: benchmarks/ is no package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("mjlab_eval", Path(__file__).with_name("mjlab_eval.py"))
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("pack")
    p.add_argument("out_dir", type=Path)
    p = sub.add_parser("motion")
    p.add_argument("task", type=Path)
    p.add_argument("out", type=Path)
    p = sub.add_parser("train")
    p.add_argument("--site", type=Path, required=True, help="mjlab's site directory (pack's archive, unpacked)")
    p.add_argument("--warp-from", type=Path, default=None, help="a site holding warp-lang, linked into mjlab's")
    p.add_argument("--motion", type=Path, required=True)
    p.add_argument("--envs", type=int, default=4096)
    p.add_argument("--iterations", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log", type=Path, required=True, help="its console log, parsed by `parse`")
    p.add_argument("--log-root", type=Path, default=Path("/tmp/mjlab_logs"))
    p.add_argument("--save-interval", type=int, default=None, help="iterations between checkpoints and ONNX exports")
    p.add_argument("--mjlab-arg", action="append", default=[], help="one more option for mjlab's train script")
    p = sub.add_parser("parse")
    p.add_argument("log", type=Path)
    p.add_argument("--json", type=Path, default=None)
    p = sub.add_parser("evaluate", help="mjlab's ONNX policy in plain MuJoCo, scored as egohtr-rl eval scores")
    p.add_argument("--onnx", type=Path, required=True, help="mjlab's g1_tracking/RUN/RUN.onnx")
    p.add_argument("--motion", type=Path, required=True, help="the clip it was trained on (mjlab's motion npz)")
    p.add_argument("--mjlab-src", type=Path, required=True, help="the unpacked mjlab wheel or pack's site (its G1 XML)")
    p.add_argument("--trials", type=int, default=64, help="noisy episodes from the first frame (default 64)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--task", type=Path, default=None, help="take reset noise and terminations from this task's [env]")
    p.add_argument("--mjlab-obs-noise", action="store_true", help="add mjlab's actor observation noise")
    p.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    from egohtr_rl.atomic import write_json
    from egohtr_rl.errors import InputError

    try:
        if args.what == "pack":
            print(pack(args.out_dir))
        elif args.what == "motion":
            print(write_motion(args.task, args.out))
        elif args.what == "train":
            if args.warp_from is not None and not (args.site / "warp").exists():
                (args.site / "warp").symlink_to((args.warp_from / "warp").resolve())
            env = train_environment(args.site, os.environ)
            cmd = train_command(
                args.site, args.motion, args.envs, args.iterations, args.seed, args.log_root, args.save_interval
            ) + list(args.mjlab_arg)
            with open(args.log, "w") as log:
                return subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT).returncode
        elif args.what == "evaluate":
            out = _evaluation().evaluate(
                args.onnx, args.motion, args.mjlab_src, args.trials, args.seed, args.task, args.mjlab_obs_noise
            )
            print(
                f"{out['trials']} noisy trials over {out['frames']} frames: SR {out['success_rate']:.3f}, "
                f"noise-free to frame {out['noise_free_end_frame']} ({out['noise_free_termination'] or 'the end'}), "
                f"body error {out['body_pos_error_mm']:.1f} mm, "
                f"episode fraction {out['mean_episode_fraction']:.3f}; {json.dumps(out['terminations_first_frame'])}"
            )
            if args.json is not None:
                write_json(args.json, out)
        else:
            if not args.log.is_file():
                raise PeerError(f"{args.log}: no such log")
            rows = parse_log(args.log.read_text(errors="replace"))
            if not rows:
                raise PeerError(f"{args.log}: no rsl_rl iteration in it")
            last = rows[-1]
            print(f"{len(rows)} iterations; last: {json.dumps(last)}")
            if args.json is not None:
                write_json(args.json, rows)
    except (PeerError, InputError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
