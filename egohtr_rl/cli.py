"""The ``egohtr-rl`` command: one subcommand per stage."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from egohtr_rl.cache import enable_jax_compilation_cache
from egohtr_rl.cli_args import Parser, number, number_list
from egohtr_rl.errors import InputError
from egohtr_rl.outputs import check_output_dir, check_output_file
from egohtr_rl.quiet import quiet_third_party
from egohtr_rl.runner.queue import RunsFailed

EXIT_USER_ERROR = 2
MAX_FPS = 1000.0  # Hz, any frame rate option
HUMAN_HEIGHT_M = (0.5, 3.0)  # --human-height bounds
MIN_PIXELS, MAX_PIXELS = 16, 4096  # video width and height (MuJoCo's offscreen buffer)


def _add_retarget(sub) -> None:
    p = sub.add_parser("retarget", help="human motion (BVH, SMPL-X npz, joint-position npy) -> G1 motion npz")
    p.add_argument("input", type=Path, help="human motion: .bvh, .npy (T, J, 3) joint positions or SMPL-X .npz")
    p.add_argument("--out", type=Path, required=True, help="output .npz (BeyondMimic format + contact labels); OUT.report.json goes beside it")
    p.add_argument("--skeleton", default="auto", help="shipped map name (e.g. holosoma_mocap), a map .toml, or auto to detect")
    p.add_argument("--fps", type=number(0, MAX_FPS, lo_open=True, unit="Hz"), default=None, help="input frame rate, if the file does not carry one")
    p.add_argument("--out-fps", type=number(0, MAX_FPS, lo_open=True, unit="Hz"), default=50.0, help="output frame rate")
    p.add_argument("--unit", default="auto", choices=["auto", "m", "cm", "mm", "inch", "cmu"], help="length unit of the input")
    p.add_argument("--up", default="auto", choices=["auto", "z", "y"], help="up axis of the input")
    p.add_argument("--terrain", type=Path, default=None, help="scene mesh in the motion's world frame")
    p.add_argument("--terrain-scale", default="scaled", choices=["scaled", "real"],
                   help="scale the terrain with the human (as in the paper) or keep it at real size")  # fmt: skip
    p.add_argument("--heading-deg", type=number(-360, 360, unit="degrees"), default=None, help="initial facing direction; default keeps the input's")
    p.add_argument("--human-height", type=number(*HUMAN_HEIGHT_M, unit="m"), default=None, help="subject height; default from bone lengths")
    p.add_argument("--fill-nan", action="store_true", help="interpolate non-finite frames instead of rejecting them")
    p.add_argument("--smplx-model", default=None, help="directory of the licensed SMPL-X model files")
    p.add_argument("--csv", type=Path, default=None, help="also write a LAFAN1-G1 CSV (Unitree SDK joint order)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=cmd_retarget)


def _add_view(sub) -> None:
    p = sub.add_parser("view", help="render a G1 motion npz to MP4 offscreen")
    p.add_argument("motion", type=Path, help="G1 motion npz (from retarget)")
    p.add_argument("--video", type=Path, required=True, help="output .mp4")
    p.add_argument("--terrain", type=Path, default=None, help="the mesh given to retarget (its transform is in the npz)")
    p.add_argument("--width", type=number(MIN_PIXELS, MAX_PIXELS, integer=True, unit="pixels"), default=480, help="video width")
    p.add_argument("--height", type=number(MIN_PIXELS, MAX_PIXELS, integer=True, unit="pixels"), default=360, help="video height")
    p.add_argument("--video-fps", type=number(0, MAX_FPS, lo_open=True, unit="Hz"), default=25.0, help="video frame rate (at most the motion's)")
    p.set_defaults(func=cmd_view)


def cmd_retarget(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.atomic import atomic_paths, write_json
    from egohtr_rl.motion.load import LoadOptions, load_human, pick_skeleton_map
    from egohtr_rl.motion.robot_io import write_lafan_csv, write_npz
    from egohtr_rl.retarget.pipeline import RetargetOptions, retarget
    from egohtr_rl.scene.mesh import load_mesh

    t0 = time.perf_counter()
    if args.out.suffix != ".npz":
        raise InputError(args.out, "--out", "expected a .npz path")
    report_path = args.out.with_suffix(".report.json")
    if args.csv is not None and args.csv.suffix.lower() != ".csv":
        raise InputError(args.csv, "--csv", "expected a .csv path")
    for path, option in ((args.out, "--out"), (report_path, "--out"), (args.csv, "--csv")):
        check_output_file(path, option)
    smap = pick_skeleton_map(args.skeleton, args.input)
    human = load_human(
        args.input,
        smap,
        LoadOptions(fps=args.fps, unit=args.unit, up=args.up, fill_nan=args.fill_nan, smplx_model=args.smplx_model),
    )
    mesh = None if args.terrain is None else load_mesh(args.terrain)
    options = RetargetOptions(
        fps_out=args.out_fps, human_height_m=args.human_height, terrain_scale=args.terrain_scale, heading_deg=args.heading_deg
    )
    result = retarget(human, smap, mesh, options, progress=not args.quiet)
    report = dict(result.report)
    wall = time.perf_counter() - t0
    input_frames_30fps = human.duration_s * 30.0 + 1
    report.update(
        {
            "terrain": None if args.terrain is None else str(args.terrain),
            "command_seconds": round(wall, 3),
            "input_frames_per_s_at_30fps": round(input_frames_30fps / wall, 1),
        }
    )
    outputs = (args.out, report_path) if args.csv is None else (args.out, report_path, args.csv)
    with atomic_paths(*outputs) as tmp:  # written together or not at all
        write_npz(tmp[0], result.motion)
        write_json(tmp[1], report)
        if args.csv is not None:
            write_lafan_csv(tmp[2], result.motion)
    if not args.quiet:
        _print_retarget_summary(args.out, report_path, report)
    return 0


def _print_retarget_summary(out: Path, report_path: Path, r: dict) -> None:
    print(f"wrote {out} ({r['output_frames']} frames at {r['output_fps']:g} fps) and {report_path}")
    print(
        f"  body error mean {r['body_error_mm']['mean']} mm | foothold median {r['foothold_error_mm']['median']} mm"
        f" | skating mean {r['foot_skating_mm_per_frame']['mean']} mm/frame | penetration max {r['max_penetration_mm']} mm"
        f" | joint-limit violations {r['joint_limit_violations']}"
    )
    print(f"  scale {r['scale']} (human {r['human_height_m']} m) | {r['input_frames_per_s_at_30fps']} input frames/s (30 fps)")


def cmd_view(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.motion.robot_io import read_npz
    from egohtr_rl.render import check_renderer, render_video
    from egohtr_rl.scene.mesh import load_mesh

    if args.video.suffix.lower() != ".mp4":
        raise InputError(args.video, "--video", "expected a .mp4 path")
    check_output_file(args.video, "--video")
    motion = read_npz(args.motion, "view")
    check_renderer()
    mesh = None if args.terrain is None else load_mesh(args.terrain, transform=motion.terrain_transform_w)
    path = render_video(motion, args.video, mesh, width=args.width, height=args.height, video_fps=args.video_fps)
    print(f"wrote {path}")
    return 0


def _add_metrics(sub) -> None:
    p = sub.add_parser("metrics", help="MPJPE, PA-/W-/WA-MPJPE, RTE, jitter, foot skating of PRED against GT")
    p.add_argument("pred", type=Path, help="prediction: any human motion file or a G1 motion npz")
    p.add_argument("gt", type=Path, help="ground truth: any human motion file or a G1 motion npz")
    p.add_argument("--joints", type=Path, default=None, help="TOML joint map ([joints] pred = \"gt\", optional [roles])")
    p.add_argument("--skeleton", default="auto", help="skeleton map for human inputs (also pairs G1 bodies with human joints)")
    p.add_argument("--out", type=Path, default=None, help="report JSON; a .segments.csv and a .png go beside it")
    p.add_argument("--lag-search", type=number(0, 60, unit="s"), default=0.0, metavar="S", help="search a time offset up to S seconds")
    p.add_argument("--last-segment", choices=["keep", "merge"], default="keep", help="keep (WHAM) or merge (TRAM)")
    p.add_argument("--segment-frames", type=number(2, integer=True), default=100, help="frames per W-/WA-MPJPE segment")
    p.set_defaults(func=cmd_metrics)


def cmd_metrics(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.metrics.motion_metrics import MetricOptions
    from egohtr_rl.metrics.report import (
        evaluate,
        format_table,
        load_joint_map,
        robot_vs_human,
        sequence_from_file,
        write_outputs,
    )

    if args.out is not None:
        if args.out.suffix.lower() != ".json":
            raise InputError(args.out, "--out", "expected a .json path (the .segments.csv and .png go beside it)")
        for path in (args.out, args.out.with_suffix(".segments.csv"), args.out.with_suffix(".png")):
            check_output_file(path, "--out")
    pred = sequence_from_file(args.pred, args.skeleton)
    gt = sequence_from_file(args.gt, args.skeleton)
    joint_map, roles = load_joint_map(args.joints) if args.joints else (None, {})
    if joint_map is None and args.skeleton != "auto":
        pred, gt, joint_map, roles = robot_vs_human(pred, gt, args.skeleton, args.pred, args.gt)
    options = MetricOptions(segment_frames=args.segment_frames, last_segment=args.last_segment)
    result = evaluate(pred, gt, joint_map, roles, options, max_lag_s=args.lag_search)
    print(f"{args.pred} vs {args.gt}: {result['summary']['frames']} frames, {result['summary']['joints']} joints")
    print(format_table(result["summary"]))
    if args.out:
        for path in write_outputs(result, args.out):
            print(f"wrote {path}")
    return 0


def _add_convert(sub) -> None:
    p = sub.add_parser("convert", help="any G1 motion (LAFAN1-G1 CSV, holosoma npz, GMR pickle, this npz) -> this project's npz at 50 fps")
    p.add_argument("input", type=Path, help="G1 motion: .csv (LAFAN1-G1), holosoma/OmniRetarget .npz, GMR .pkl or this project's .npz")
    p.add_argument("--out", type=Path, required=True, help="output .npz (BeyondMimic format + contact labels)")
    p.add_argument("--fps", type=number(0, MAX_FPS, lo_open=True, unit="Hz"), default=None,
                   help="input frame rate; default the file's own (LAFAN1 CSV: 30)")  # fmt: skip
    p.add_argument("--terrain", type=Path, default=None, help="scene mesh the clip moves on, for deriving missing contact labels")
    p.add_argument("--transform", type=Path, default=None,
                   help="4x4 terrain mesh -> motion world (.npy or .txt), written as terrain_transform_w")  # fmt: skip
    p.set_defaults(func=cmd_convert)


def cmd_convert(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.motion.convert import FORMATS, convert_g1_motion, warn_identity_transform
    from egohtr_rl.motion.robot_io import write_npz
    from egohtr_rl.scene.mesh import load_mesh, load_transform

    if args.out.suffix.lower() != ".npz":
        raise InputError(args.out, "--out", "expected a .npz path")
    check_output_file(args.out, "--out")
    mesh = None if args.terrain is None else load_mesh(args.terrain)
    transform = None if args.transform is None else load_transform(args.transform)
    result = convert_g1_motion(args.input, fps=args.fps, terrain_mesh=mesh, terrain_transform_w=transform)
    if mesh is not None and not result.has_terrain_transform:
        warn_identity_transform("convert", args.input, args.terrain)
    write_npz(args.out, result.motion)
    m = result.motion
    contacts = "derived from the feet" if result.contacts_derived else "from the file"
    print(f"wrote {args.out} ({m.num_frames} frames at {m.fps:g} fps) from {FORMATS[result.format]}; contact labels {contacts}"
          f" (left {m.contact[:, 0].mean():.0%}, right {m.contact[:, 1].mean():.0%} of frames)")  # fmt: skip
    return 0


def _add_task(sub) -> None:
    p = sub.add_parser("task", help="task files: `task new` makes one from a motion file")
    tsub = p.add_subparsers(dest="task_command", required=True, metavar="{new}")
    n = tsub.add_parser("new", help="motion file (human or G1) -> reference npz + task file, scene built and starts checked")
    n.add_argument("name", help="task name (letters, digits, '_' or '-')")
    n.add_argument("--motion", type=Path, required=True, help="human motion (BVH, .npy joint positions, SMPL-X) or G1 motion (any `convert` layout)")
    n.add_argument("--skeleton", default="auto", help="skeleton map for human input (name or .toml)")
    n.add_argument("--terrain", type=Path, default=None, help="scene mesh in the motion's world")
    n.add_argument("--terrain-scale", choices=("scaled", "real"), default="scaled", help="human input: scale the terrain with the human")
    n.add_argument("--out", type=Path, default=None, help="task file (default: tasks/NAME.toml); NAME_g1.npz goes beside it")
    n.set_defaults(func=cmd_task_new)


def cmd_task_new(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.task_new import new_task

    made = new_task(args.name, args.motion, args.out, args.skeleton, args.terrain, args.terrain_scale)
    r = made.report
    print(f"wrote {made.task_path} and {made.reference_path} (+ report); valid start frames {r['valid_start_frames']}")
    keys = ("body_error_mm", "foothold_error_mm", "max_penetration_mm", "joint_limit_violations", "format", "contacts_derived", "scene")
    brief = lambda v: v.get("mean", v) if isinstance(v, dict) and "mean" in v else v  # noqa: E731
    print("  " + ", ".join(f"{k} {brief(r[k])}" for k in keys if k in r))
    print(f"train it: python train.py --task {made.task_path}")
    return 0


def _add_scene(sub) -> None:
    p = sub.add_parser("scene", help="scene mesh -> cropped convex terrain (coacd), heightmap, MJCF, report")
    p.add_argument("mesh", type=Path, help="OBJ (with MTL), PLY, STL or GLB, metres, z-up")
    p.add_argument("--out", type=Path, required=True, help="output directory (replaced whole)")
    p.add_argument("--motion", type=Path, default=None, help="G1 motion npz: crop to its footprint, use its terrain transform")
    p.add_argument("--transform", type=Path, default=None, help="4x4 scene->world alignment (.npy or .txt), applied first")
    p.add_argument("--rebuild", action="store_true", help="ignore the cache")
    p.add_argument("--max-hulls", type=number(1, 1024, integer=True), default=32, help="most convex hulls (coacd)")
    p.add_argument("--max-hull-vertices", type=number(4, 1024, integer=True), default=64, help="most vertices per hull")
    p.add_argument("--threshold", type=number(0, 1, lo_open=True), default=0.05, help="coacd concavity threshold")
    p.add_argument("--resolution", type=number(0.001, 1.0, unit="m"), default=0.02, help="heightmap cell size")
    p.add_argument("--min-iou", type=number(0, 1), default=0.9,
                   help="refuse (exit 2, report.json written) a terrain whose volume IoU with the mesh is below this")  # fmt: skip
    p.set_defaults(func=cmd_scene)


def cmd_scene(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    import numpy as np
    from tqdm import tqdm

    from egohtr_rl.atomic import write_json
    from egohtr_rl.motion.robot_io import read_npz
    from egohtr_rl.scene.build import LowFidelityError, SceneOptions, build_cached, footprint_from_motion, save_terrain
    from egohtr_rl.scene.convex import ConvexOptions
    from egohtr_rl.scene.mesh import load_transform
    from egohtr_rl.scene.preview import write_preview

    t0 = time.perf_counter()
    check_output_dir(args.out, "--out")
    if not args.mesh.is_file():
        raise InputError(args.mesh, None, "mesh file not found")
    transform = np.eye(4) if args.transform is None else load_transform(args.transform)
    motion = None
    if args.motion is not None:
        motion = read_npz(args.motion, "scene --motion")
        transform = motion.terrain_transform_w @ transform
    options = SceneOptions(
        convex=ConvexOptions(threshold=args.threshold, max_hulls=args.max_hulls, max_hull_vertices=args.max_hull_vertices),
        heightmap_resolution_m=args.resolution,
    )
    footprint = None if motion is None else footprint_from_motion(motion)
    with tqdm(total=4, desc="scene", disable=None) as bar:
        def step(name):
            bar.set_postfix_str(name)
            bar.update(1)

        try:
            terrain, hit, _ = build_cached(args.mesh, transform, footprint, options, rebuild=args.rebuild, progress=step, min_volume_iou=args.min_iou)
        except LowFidelityError as err:  # the report is what the user needs to see why
            fresh = not args.out.exists() or not any(args.out.iterdir())
            report = args.out / "report.json" if fresh else args.out.with_name(args.out.name + ".report.json")
            write_json(report, err.terrain.report)  # an existing scene in --out is left as it was
            raise InputError(err.path, None, f"{err.problem}; report in {report}") from None
    save_terrain(terrain, args.out, extra=lambda d: write_preview(d / "preview.png", terrain.heightmap, motion))
    r = terrain.report
    print(f"wrote {args.out} ({'cache hit' if hit else 'built'} in {time.perf_counter() - t0:.2f} s)")
    print(
        f"  pieces {r['pieces']} ({r['boxes']} boxes, {r['mesh_hulls']} hulls, {r['total_vertices']} vertices) | volume IoU {r['volume_iou']}"
        f" | surface deviation mean/max {r['surface_deviation_mean_m'] * 1e3:.1f}/{r['surface_deviation_max_m'] * 1e3:.1f} mm"
        f" | heightmap error p95 {r['heightmap_error_p95_m'] * 1e3:.1f} mm"
    )
    return 0


def _add_suite(sub) -> None:
    p = sub.add_parser("suite", help="the benchmark suite: `suite build` makes its task files from public inputs")
    ssub = p.add_subparsers(dest="suite_command", required=True, metavar="{build}")
    b = ssub.add_parser("build", help="every task of a suite manifest -> task files (downloads the holosoma wheel with pip)")
    b.add_argument("--manifest", type=Path, default=Path("tasks/suite.toml"), help="suite manifest ([[task]] entries)")
    b.add_argument("--out", type=Path, default=Path("tasks/suite"), help="directory of the task files (their data goes in OUT/data)")
    b.add_argument("--wheel", type=Path, default=None, help="a local holosoma_retargeting-0.1.0 wheel instead of downloading it")
    b.add_argument("--only", nargs="+", default=(), metavar="NAME", help="build only these tasks")
    b.set_defaults(func=cmd_suite_build)


def cmd_suite_build(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.suite.build import build_suite

    if args.wheel is not None and not args.wheel.is_file():
        raise InputError(args.wheel, "--wheel", "file not found")
    if args.out.exists() and not args.out.is_dir():
        raise InputError(args.out, "--out", "is an existing file; expected a directory")
    paths = build_suite(args.manifest, args.out, args.wheel, tuple(args.only))
    print(f"{len(paths)} tasks in {args.out}: " + " ".join(p.name for p in paths))
    print(f"train them all: egohtr-rl train {args.out}/*.toml")
    return 0


def _add_train(sub) -> None:
    p = sub.add_parser("train", help="train each task's expert (MJX + brax PPO); resumes; several tasks form one queue")
    p.add_argument("tasks", type=Path, nargs="+", metavar="TASK", help="task files (tasks/*.toml); several: one queue, one run each")
    p.add_argument("--out", type=Path, default=None,
                   help="one task: its run directory (default runs/<task name>); a queue: the directory of its runs and "
                        "results (default runs/suite)")  # fmt: skip
    p.add_argument("--smoke", action="store_true", help="a tiny CPU run: compile everything, a few updates")
    p.add_argument("--steps", type=number(1, integer=True), default=None, help="total env steps (overrides ppo.num_timesteps)")
    p.add_argument("--num-envs", type=number(1, integer=True), default=None, help="parallel envs (overrides ppo.num_envs)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="override a task option")
    p.add_argument("--time-budget-min", type=number(0, unit="minutes"), default=None, metavar="MIN",
                   help="per task: start no new iteration after MIN minutes of training wall-clock, summed over resumes")  # fmt: skip
    p.add_argument("--runs-per-device", type=number(1, integer=True), default=None,
                   help="queue: runs trained at once on each visible GPU (default 1)")  # fmt: skip
    p.add_argument("--ray-address", default=None, help="queue: one Ray task (1 GPU) per run on this existing cluster")
    p.add_argument("--store", type=Path, default=None, metavar="DIR",
                   help="queue: keep each finished task's row and curve here (e.g. docs/results/suite) and skip tasks already in it")  # fmt: skip
    p.set_defaults(func=cmd_train)


def _overrides(args) -> dict:
    """Task-option overrides of a train/ablate command: the smoke preset, then each ``--set``."""
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.train.presets import SMOKE, merge, parse_set

    try:
        return merge(SMOKE if args.smoke else {}, parse_set(args.set))
    except ValueError as err:
        raise InputError(None, "--set", str(err)) from None


def cmd_train(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.train.config import load_run_config

    overrides = _overrides(args)
    ppo = overrides.setdefault("ppo", {})
    if args.steps is not None:
        ppo["num_timesteps"] = args.steps
    if args.num_envs is not None:
        ppo["num_envs"] = args.num_envs
    cfgs = [load_run_config(task, overrides, "--set") for task in args.tasks]  # every file checked before anything runs
    budget_s = None if args.time_budget_min is None else 60.0 * args.time_budget_min
    if len(cfgs) > 1 or args.runs_per_device is not None or args.ray_address is not None or args.store is not None:
        return _train_queue(args, cfgs, overrides, budget_s)
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.train.run import train

    cfg = cfgs[0]
    run_dir = args.out or Path("runs") / (cfg.task.name + ("_smoke" if args.smoke else ""))
    check_output_dir(run_dir, "--out")
    final = train(cfg, run_dir, time_budget_s=budget_s)
    print(f"run {run_dir}: " + ", ".join(f"{k} {v:.3g}" for k, v in final.items() if isinstance(v, float)))
    return 0


def _train_queue(args, cfgs, overrides: dict, budget_s: float | None) -> int:
    """One run per task in ``args.out``; a finished run is skipped, a killed one resumes; the summary
    is rewritten as each run ends."""
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.runner.queue import run_with_results
    from egohtr_rl.runner.spec import RunSpec
    from egohtr_rl.runner.store import ResultStore
    from egohtr_rl.suite.summary import SUMMARY_FILES, task_result, write_summary

    seen: dict[str, Path] = {}
    for task, cfg in zip(args.tasks, cfgs):
        if cfg.task.name in seen:
            raise InputError(task, "name", f"task name {cfg.task.name!r} is also the name of {seen[cfg.task.name]}: each run needs its own")
        seen[cfg.task.name] = task
    out = args.out or Path("runs") / ("suite_smoke" if args.smoke else "suite")
    check_output_dir(out, "--out")
    if args.store is not None:
        check_output_dir(args.store, "--store")
    runs = [
        RunSpec(cfg.task.name, cfg.ppo.seed, str(task.resolve()), overrides, time_budget_s=budget_s, run_name=cfg.task.name)
        for task, cfg in zip(args.tasks, cfgs)
    ]  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    store = None if args.store is None else ResultStore(args.store)

    def result(spec, run_dir) -> tuple[dict, dict]:
        row = task_result(run_dir, spec)
        return row, {k: row[f"curve_{k}"] for k in ("env_steps", "wall_s", "success_rate")}

    def summarize(rows: dict) -> None:  # the table (and the store's) as each run ends
        if store:
            write_summary(store.root, runs, rows)
        write_summary(out, runs, rows)

    run_with_results(runs, out, result, store, summarize, args.runs_per_device or 1, args.ray_address, noun="tasks")
    print(f"wrote {', '.join(str(out / n) for n in SUMMARY_FILES)}")
    print((out / "results.md").read_text())
    return 0


def _add_eval(sub) -> None:
    p = sub.add_parser("eval", help="evaluate a run's latest checkpoint; optionally render its rollout")
    p.add_argument("run", type=Path, help="run directory")
    p.add_argument("--video", type=Path, default=None, help="also render the noise-free episode's rollout to this .mp4")
    p.add_argument(
        "--envs", type=number(2, integer=True), default=None,
        help="evaluation episodes, half from the first frame, half over the bins (default: 2048 on a GPU, 64 on a CPU)",
    )  # fmt: skip
    p.add_argument(
        "--noise-free", action="store_true",
        help="start every episode from the reference state with a nominal robot (default: the training reset noise, "
        "observation noise and randomisation without pushes, plus one noise-free episode)",
    )  # fmt: skip
    p.add_argument(
        "--allow-changed-reference", action="store_true",
        help="use the run's input files even if their bytes changed since it trained (config.json records their sha256)",
    )  # fmt: skip
    p.set_defaults(func=cmd_eval)


def default_eval_envs() -> int:
    """mjlab's 1024 first-frame episodes on a GPU; a CPU gets a number it can run in minutes."""
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    import jax

    return 2048 if jax.default_backend() == "gpu" else 64


def cmd_eval(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.train.evaluate_run import evaluate_run

    if args.video is not None and args.video.suffix.lower() != ".mp4":
        raise InputError(args.video, "--video", "expected a .mp4 path")
    check_output_file(args.video, "--video")
    if args.run.is_dir():
        check_output_file(args.run / "eval.json", "run")
    if args.video is not None:
        # lazy: the subcommand's own stack, imported once its arguments have been checked
        from egohtr_rl.render import check_renderer

        check_renderer()
    envs = args.envs if args.envs is not None else default_eval_envs()
    result = evaluate_run(args.run, envs, args.video, noisy=not args.noise_free, allow_changed_reference=args.allow_changed_reference)
    print(json.dumps({k: v for k, v in result.items() if not isinstance(v, list)}, indent=1))
    for row in result["bins"]:
        print(f"  bin {row['bin']:3d} (from {row['start_s']:6.2f} s): success {100 * row['success_rate']:5.1f} %, mean frame reached {row['mean_end_frame']:.0f}")
    return 0


def _add_export(sub) -> None:
    p = sub.add_parser("export", help="a run's policy as ONNX for the G1, checked at export")
    p.add_argument("run", type=Path, help="run directory (trained)")
    p.add_argument("--out", type=Path, default=None, help="output .onnx (default: RUN/policy.onnx); OUT.json goes beside it")
    p.add_argument("--dynamic-batch", action="store_true", help="a batch dimension of any size instead of 1")
    p.add_argument(
        "--allow-changed-reference", action="store_true",
        help="use the run's input files even if their bytes changed since it trained (config.json records their sha256)",
    )  # fmt: skip
    p.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.export.export_run import export_run

    out = args.out or args.run / "policy.onnx"
    if out.suffix.lower() != ".onnx":
        raise InputError(out, "--out", "expected a .onnx path")
    if args.out is not None or args.run.is_dir():
        check_output_file(out, "--out")
        check_output_file(Path(str(out) + ".json"), "--out")
    report = export_run(args.run, out, args.dynamic_batch, args.allow_changed_reference)
    print(json.dumps(report, indent=1))
    return 0 if report["parity_ok"] else 1


def _add_ablate(sub) -> None:
    p = sub.add_parser("ablate", help="sweeps: root-position noise, contact reward")
    kinds = p.add_subparsers(dest="ablation", required=True)
    for name, helptext in (("root-noise", "train on references with root-position noise"), ("contact-reward", "pi_0 (tracking only) vs pi_1 (+ contact reward)")):
        q = kinds.add_parser(name, help=helptext)
        q.add_argument("--task", type=Path, required=True, help="task file (tasks/*.toml)")
        q.add_argument("--seeds", type=number(1, integer=True), default=5, help="seeds per arm")
        q.add_argument("--out", type=Path, default=None, help="sweep directory (default runs/<task>_<ablation>)")
        q.add_argument("--steps", type=number(1, integer=True), default=None, help="env steps per run (default: the task's ppo.num_timesteps)")
        q.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="override a task option")
        q.add_argument("--smoke", action="store_true", help="tiny CPU runs")
        q.add_argument("--runs-per-device", type=number(1, integer=True), default=1, help="pack several small runs onto one GPU")
        q.add_argument("--ray-address", default=None, help="run on an existing Ray cluster instead")
        q.add_argument("--time-budget-min", type=number(0, unit="minutes"), default=None, metavar="MIN",
                       help="per run: training wall-clock (compilation included), summed over resumes")  # fmt: skip
        q.add_argument("--store", type=Path, default=None, metavar="DIR",
                       help="keep each finished run's results here (e.g. docs/results/ablations/NAME) and skip runs already in it")  # fmt: skip
        if name == "root-noise":
            q.add_argument("--sigmas", type=number_list(0, unit="m"), default="0,0.025,0.05,0.1,0.2", help="comma-separated, metres")
            q.add_argument("--noise", choices=["iid", "drift"], default="iid", help="i.i.d. per frame or a drifting offset")
            q.add_argument("--corr-time", type=number(0, lo_open=True, unit="s"), default=1.0, help="drift correlation time")
        q.set_defaults(func=cmd_ablate)
    p.set_defaults(func=cmd_ablate)


def cmd_ablate(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.ablate.results import run_result, write_results
    from egohtr_rl.runner.queue import run_with_results
    from egohtr_rl.runner.spec import RunSpec
    from egohtr_rl.runner.store import ResultStore
    from egohtr_rl.train.config import load_run_config
    from egohtr_rl.train.presets import merge

    overrides = _overrides(args)
    cfg = load_run_config(args.task, overrides, "--set")
    steps = args.steps or cfg.ppo.num_timesteps
    out = args.out or Path("runs") / f"{cfg.task.name}_{args.ablation}"
    check_output_dir(out, "--out")
    task = str(args.task.resolve())
    budget_s = None if args.time_budget_min is None else 60.0 * args.time_budget_min
    if args.store is not None:
        check_output_dir(args.store, "--store")
    if args.ablation == "root-noise":
        runs = [
            RunSpec(f"sigma={s:g}", seed, task, overrides, s, args.noise, args.corr_time, num_timesteps=steps, time_budget_s=budget_s)
            for s in args.sigmas for seed in range(args.seeds)
        ]  # fmt: skip
        title = f"root noise ({args.noise})"
    else:
        runs = [
            RunSpec(arm, seed, task, merge(overrides, arm_overrides), num_timesteps=steps, time_budget_s=budget_s)
            for arm, arm_overrides in (("pi0 tracking only", {"env": {"rewards": {"contact": 0.0}}}), ("pi1 + contact reward", {}))
            for seed in range(args.seeds)
        ]  # fmt: skip
        title = "contact reward"
    out.mkdir(parents=True, exist_ok=True)
    store = None if args.store is None else ResultStore(args.store)

    def result(spec, run_dir) -> tuple[dict, dict]:
        row = run_result(run_dir, spec)
        return row, {"env_steps": row["curve_steps"], "success_rate": row["curve_sr"]}

    written: list[Path] = []

    def tables(rows: dict) -> None:  # the store's tables grow as each run ends: nothing is lost with the machine
        results = [rows[r.name] for r in runs if r.name in rows]
        if store:
            write_results(store.root, results, title)
        written[:] = write_results(out, results, title)

    run_with_results(runs, out, result, store, tables, args.runs_per_device, args.ray_address)
    for path in written:
        print(f"wrote {path}")
    print((out / "results.md").read_text())
    return 0


def _add_play(sub) -> None:
    p = sub.add_parser("play", help="drive plain MuJoCo from a policy.onnx file alone (sim-to-sim)")
    p.add_argument("policy", type=Path, help="policy .onnx written by export")
    p.add_argument("--task", type=Path, required=True, help="task file whose terrain to play on")
    p.add_argument("--video", type=Path, default=None, help="also render the rollout to this .mp4")
    p.set_defaults(func=cmd_play)


def cmd_play(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.export.sim2sim import play
    from egohtr_rl.tasks import load_task

    if args.video is not None and args.video.suffix.lower() != ".mp4":
        raise InputError(args.video, "--video", "expected a .mp4 path")
    check_output_file(args.video, "--video")
    load_task(args.task)  # a bad task file fails before the policy is loaded
    if args.video is not None:
        # lazy: the subcommand's own stack, imported once its arguments have been checked
        from egohtr_rl.render import check_renderer

        check_renderer()
    result = play(args.policy, args.task, args.video)
    print(json.dumps(result, indent=1))
    return 0


def build_parser() -> Parser:
    parser = Parser(prog="egohtr-rl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_retarget(sub)
    _add_view(sub)
    _add_convert(sub)
    _add_metrics(sub)
    _add_scene(sub)
    _add_task(sub)
    _add_suite(sub)
    _add_train(sub)
    _add_eval(sub)
    _add_export(sub)
    _add_ablate(sub)
    _add_play(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; a user mistake prints one line and returns 2. As a program (``argv`` None)
    known third-party noise is filtered out of stderr."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exit_:  # usage errors (status 2) and --help (0)
        return exit_.code if isinstance(exit_.code, int) else EXIT_USER_ERROR
    enable_jax_compilation_cache()
    quiet_third_party(filter_native_stderr=argv is None)
    try:
        return args.func(args)
    except InputError as err:
        print(f"egohtr-rl {args.command}: error: {err}", file=sys.stderr)
        return EXIT_USER_ERROR
    except RunsFailed as err:  # each failed run's log says why; the finished runs are kept
        print(f"egohtr-rl {args.command}: {err}", file=sys.stderr)
        return 1
    except OSError as err:
        if err.filename is None:
            raise
        # the environment, not the program: a full disk, a permission changed mid-run
        print(f"egohtr-rl {args.command}: error: {err.filename}: {err.strerror}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
