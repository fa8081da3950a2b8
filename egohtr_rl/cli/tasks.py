"""Terrains and task files: ``scene``, ``task new`` and ``suite build``."""

from __future__ import annotations

import time
from pathlib import Path

from egohtr_rl.cli.args import number
from egohtr_rl.errors import InputError
from egohtr_rl.outputs import check_output_dir


def add_scene(sub) -> None:
    p = sub.add_parser("scene", help="scene mesh -> cropped convex terrain (coacd), heightmap, MJCF, report")
    p.add_argument("mesh", type=Path, help="OBJ (with MTL), PLY, STL or GLB, metres, z-up")
    p.add_argument("--out", type=Path, required=True, help="output directory (replaced whole)")
    p.add_argument(
        "--motion", type=Path, default=None, help="G1 motion npz: crop to its footprint, use its terrain transform"
    )
    p.add_argument(
        "--transform", type=Path, default=None, help="4x4 scene->world alignment (.npy or .txt), applied first"
    )
    p.add_argument("--rebuild", action="store_true", help="ignore the cache")
    p.add_argument("--max-hulls", type=number(1, 1024, integer=True), default=32, help="most convex hulls (coacd)")
    p.add_argument("--max-hull-vertices", type=number(4, 1024, integer=True), default=64, help="most vertices per hull")
    p.add_argument("--threshold", type=number(0, 1, lo_open=True), default=0.05, help="coacd concavity threshold")
    p.add_argument("--resolution", type=number(0.001, 1.0, unit="m"), default=0.02, help="heightmap cell size")
    p.add_argument(
        "--min-iou",
        type=number(0, 1),
        default=0.9,
        help="refuse (exit 2, report.json written) a terrain whose volume IoU with the mesh is below this",
    )
    p.set_defaults(func=cmd_scene)


def cmd_scene(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    import numpy as np
    from tqdm import tqdm

    from egohtr_rl.atomic import write_json
    from egohtr_rl.g1motion.robot_io import read_npz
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
        convex=ConvexOptions(
            threshold=args.threshold, max_hulls=args.max_hulls, max_hull_vertices=args.max_hull_vertices
        ),
        heightmap_resolution_m=args.resolution,
    )
    footprint = None if motion is None else footprint_from_motion(motion)
    with tqdm(total=4, desc="scene", disable=None) as bar:

        def step(name):
            bar.set_postfix_str(name)
            bar.update(1)

        try:
            terrain, hit, _ = build_cached(
                args.mesh,
                transform,
                footprint,
                options,
                rebuild=args.rebuild,
                progress=step,
                min_volume_iou=args.min_iou,
            )
        except LowFidelityError as err:  # the report is what the user needs to see why
            fresh = not args.out.exists() or not any(args.out.iterdir())
            report = args.out / "report.json" if fresh else args.out.with_name(args.out.name + ".report.json")
            write_json(report, err.terrain.report)  # an existing scene in --out is left as it was
            raise InputError(err.path, None, f"{err.problem}; report in {report}") from None
    save_terrain(terrain, args.out, extra=lambda d: write_preview(d / "preview.png", terrain.heightmap, motion))
    r = terrain.report
    print(f"wrote {args.out} ({'cache hit' if hit else 'built'} in {time.perf_counter() - t0:.2f} s)")
    print(
        f"  pieces {r['pieces']} ({r['boxes']} boxes, {r['mesh_hulls']} hulls, {r['total_vertices']} vertices) | "
        f"volume IoU {r['volume_iou']}"
        " | surface deviation mean/max "
        f"{r['surface_deviation_mean_m'] * 1e3:.1f}/{r['surface_deviation_max_m'] * 1e3:.1f} mm"
        f" | heightmap error p95 {r['heightmap_error_p95_m'] * 1e3:.1f} mm"
    )
    return 0


def add_task(sub) -> None:
    p = sub.add_parser("task", help="task files: `task new` makes one from a motion file")
    tsub = p.add_subparsers(dest="task_command", required=True, metavar="{new}")
    n = tsub.add_parser(
        "new", help="motion file (human or G1) -> reference npz + task file, scene built and starts checked"
    )
    n.add_argument("name", help="task name (letters, digits, '_' or '-')")
    n.add_argument(
        "--motion",
        type=Path,
        required=True,
        help="human motion (BVH, .npy joint positions, SMPL-X) or G1 motion (any `convert` layout)",
    )
    n.add_argument("--skeleton", default="auto", help="skeleton map for human input (name or .toml)")
    n.add_argument("--terrain", type=Path, default=None, help="scene mesh in the motion's world")
    n.add_argument(
        "--terrain-scale",
        choices=("scaled", "real"),
        default="scaled",
        help="human input: scale the terrain with the human",
    )
    n.add_argument(
        "--out", type=Path, default=None, help="task file (default: tasks/NAME.toml); NAME_g1.npz goes beside it"
    )
    n.set_defaults(func=cmd_task_new)


def cmd_task_new(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.task_new import new_task

    made = new_task(args.name, args.motion, args.out, args.skeleton, args.terrain, args.terrain_scale)
    r = made.report
    print(f"wrote {made.task_path} and {made.reference_path} (+ report); valid start frames {r['valid_start_frames']}")
    keys = (
        "body_error_mm",
        "foothold_error_mm",
        "max_penetration_mm",
        "joint_limit_violations",
        "format",
        "contacts_derived",
        "scene",
    )
    brief = lambda v: v.get("mean", v) if isinstance(v, dict) and "mean" in v else v  # noqa: E731
    print("  " + ", ".join(f"{k} {brief(r[k])}" for k in keys if k in r))
    print(f"train it: python train.py --task {made.task_path}")
    return 0


def add_suite(sub) -> None:
    p = sub.add_parser("suite", help="the benchmark suite: `suite build` makes its task files from public inputs")
    ssub = p.add_subparsers(dest="suite_command", required=True, metavar="{build}")
    b = ssub.add_parser(
        "build", help="every task of a suite manifest -> task files (downloads the holosoma wheel with pip)"
    )
    b.add_argument("--manifest", type=Path, default=Path("tasks/suite.toml"), help="suite manifest ([[task]] entries)")
    b.add_argument(
        "--out",
        type=Path,
        default=Path("tasks/suite"),
        help="directory of the task files (their data goes in OUT/data)",
    )
    b.add_argument(
        "--wheel", type=Path, default=None, help="a local holosoma_retargeting-0.1.0 wheel instead of downloading it"
    )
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
