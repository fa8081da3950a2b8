"""Motion files: retarget a human clip, convert a G1 clip, compare two."""

from __future__ import annotations

import time
from pathlib import Path

from egohtr_rl.cli.args import MAX_FPS, add_human_options, human_load_options, number, retarget_options
from egohtr_rl.errors import InputError
from egohtr_rl.outputs import check_output_file


def add_retarget(sub) -> None:
    p = sub.add_parser("retarget", help="human motion (BVH, SMPL-X npz, joint-position npy) -> G1 motion npz")
    p.add_argument("input", type=Path, help="human motion: .bvh, .npy (T, J, 3) joint positions or SMPL-X .npz")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output .npz (BeyondMimic format + contact labels); OUT.report.json goes beside it",
    )
    p.add_argument(
        "--skeleton", default="auto", help="shipped map name (e.g. holosoma_mocap), a map .toml, or auto to detect"
    )
    p.add_argument("--terrain", type=Path, default=None, help="scene mesh in the motion's world frame")
    add_human_options(p)
    p.add_argument("--csv", type=Path, default=None, help="also write a LAFAN1-G1 CSV (Unitree SDK joint order)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=cmd_retarget)


def cmd_retarget(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.atomic import atomic_paths, write_json
    from egohtr_rl.g1motion.robot_io import write_lafan_csv, write_npz
    from egohtr_rl.motion.load import load_human, pick_skeleton_map
    from egohtr_rl.retarget.pipeline import retarget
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
    human = load_human(args.input, smap, human_load_options(args))
    mesh = None if args.terrain is None else load_mesh(args.terrain)
    result = retarget(human, smap, mesh, retarget_options(args), progress=not args.quiet)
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
        print_retarget_summary(args.out, report_path, report)
    return 0


def print_retarget_summary(out: Path, report_path: Path, r: dict) -> None:
    print(f"wrote {out} ({r['output_frames']} frames at {r['output_fps']:g} fps) and {report_path}")
    print(
        f"  body error mean {r['body_error_mm']['mean']} mm | foothold median {r['foothold_error_mm']['median']} mm"
        f" | skating mean {r['foot_skating_mm_per_frame']['mean']} mm/frame | penetration max "
        f"{r['max_penetration_mm']} mm"
        f" | joint-limit violations {r['joint_limit_violations']}"
    )
    print(
        f"  scale {r['scale']} (human {r['human_height_m']} m) | {r['input_frames_per_s_at_30fps']} input frames/s "
        "(30 fps)"
    )


def add_convert(sub) -> None:
    p = sub.add_parser(
        "convert",
        help="any G1 motion (LAFAN1-G1 CSV, holosoma npz, GMR pickle, this npz) -> this project's npz at 50 fps",
    )
    p.add_argument(
        "input",
        type=Path,
        help="G1 motion: .csv (LAFAN1-G1), holosoma/OmniRetarget .npz, GMR .pkl or this project's .npz",
    )
    p.add_argument("--out", type=Path, required=True, help="output .npz (BeyondMimic format + contact labels)")
    p.add_argument(
        "--fps",
        type=number(0, MAX_FPS, lo_open=True, unit="Hz"),
        default=None,
        help="input frame rate; default the file's own (LAFAN1 CSV: 30)",
    )
    p.add_argument(
        "--terrain", type=Path, default=None, help="scene mesh the clip moves on, for deriving missing contact labels"
    )
    p.add_argument(
        "--transform",
        type=Path,
        default=None,
        help="4x4 terrain mesh -> motion world (.npy or .txt), written as terrain_transform_w",
    )
    p.set_defaults(func=cmd_convert)


def cmd_convert(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.g1motion.convert import convert_g1_motion, warn_identity_transform
    from egohtr_rl.g1motion.detect import FORMATS
    from egohtr_rl.g1motion.robot_io import write_npz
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
    print(
        f"wrote {args.out} ({m.num_frames} frames at {m.fps:g} fps) from {FORMATS[result.format]}; contact labels "
        f"{contacts}"
        f" (left {m.contact[:, 0].mean():.0%}, right {m.contact[:, 1].mean():.0%} of frames)"
    )
    return 0


def add_metrics(sub) -> None:
    p = sub.add_parser("metrics", help="MPJPE, PA-/W-/WA-MPJPE, RTE, jitter, foot skating of PRED against GT")
    p.add_argument("pred", type=Path, help="prediction: any human motion file or a G1 motion npz")
    p.add_argument("gt", type=Path, help="ground truth: any human motion file or a G1 motion npz")
    p.add_argument("--joints", type=Path, default=None, help='TOML joint map ([joints] pred = "gt", optional [roles])')
    p.add_argument(
        "--skeleton", default="auto", help="skeleton map for human inputs (also pairs G1 bodies with human joints)"
    )
    p.add_argument("--out", type=Path, default=None, help="report JSON; a .segments.csv and a .png go beside it")
    p.add_argument(
        "--lag-search",
        type=number(0, 60, unit="s"),
        default=0.0,
        metavar="S",
        help="search a time offset up to S seconds",
    )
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
