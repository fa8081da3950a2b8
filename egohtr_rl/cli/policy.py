"""A trained policy: ``eval`` a run, ``export`` it as ONNX, ``play`` the ONNX file in plain MuJoCo."""

from __future__ import annotations

import json
from pathlib import Path

from egohtr_rl.cli.args import number, set_overrides
from egohtr_rl.errors import InputError
from egohtr_rl.outputs import check_output_file


def add_eval(sub) -> None:
    p = sub.add_parser("eval", help="evaluate a run's latest checkpoint; optionally render its rollout")
    p.add_argument("run", type=Path, help="run directory")
    p.add_argument("--video", type=Path, default=None, help="also render the noise-free episode's rollout to this .mp4")
    p.add_argument(
        "--envs",
        type=number(2, integer=True),
        default=None,
        help="evaluation episodes, half from the first frame, half over the bins (default: 2048 on a GPU, 64 on a CPU)",
    )
    p.add_argument(
        "--noise-free",
        action="store_true",
        help="start every episode from the reference state with a nominal robot (default: the training reset noise, "
        "observation noise and randomisation without pushes, plus one noise-free episode)",
    )
    p.add_argument(
        "--allow-changed-reference",
        action="store_true",
        help=(
            "use the run's input files even if their bytes changed since it trained (config.json records their sha256)"
        ),
    )
    p.add_argument(
        "--physics",
        choices=("auto", "jax", "warp", "native"),
        default=None,
        help="evaluate on this physics instead of the run's own (auto: MJX-Warp on a GPU, MuJoCo C on a CPU), e.g. a "
        "GPU run on a laptop",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="env.KEY=VALUE",
        help="evaluate under this env option instead of the run's own (e.g. env.terminations.foot_pos_xy_m=0, "
        "env.reset_noise.lin_vel_m_s=0); eval.json records it",
    )
    p.set_defaults(func=cmd_eval)


def default_eval_envs() -> int:
    """mjlab's 1024 first-frame episodes on a GPU; a CPU gets a number it can run in minutes."""
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    import jax

    return 2048 if jax.default_backend() == "gpu" else 64


def cmd_eval(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.train.eval_report import ends_line
    from egohtr_rl.train.evaluate_run import evaluate_run

    overrides = set_overrides(args.set)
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
    result = evaluate_run(
        args.run,
        envs,
        args.video,
        noisy=not args.noise_free,
        allow_changed_reference=args.allow_changed_reference,
        physics=args.physics,
        env_overrides=overrides,
    )
    print(json.dumps({k: v for k, v in result.items() if not isinstance(v, list)}, indent=1))
    for row in result["bins"]:
        print(
            f"  bin {row['bin']:3d} (from {row['start_s']:6.2f} s): success {100 * row['success_rate']:5.1f} %, mean "
            f"frame reached {row['mean_end_frame']:.0f}"
        )
    print("  " + ends_line(result["first_frame_ends_by_phase"]))
    return 0


def add_export(sub) -> None:
    p = sub.add_parser("export", help="a run's policy as ONNX for the G1, checked at export")
    p.add_argument("run", type=Path, help="run directory (trained)")
    p.add_argument(
        "--out", type=Path, default=None, help="output .onnx (default: RUN/policy.onnx); OUT.json goes beside it"
    )
    p.add_argument("--dynamic-batch", action="store_true", help="a batch dimension of any size instead of 1")
    p.add_argument(
        "--allow-changed-reference",
        action="store_true",
        help=(
            "use the run's input files even if their bytes changed since it trained (config.json records their sha256)"
        ),
    )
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


def add_play(sub) -> None:
    p = sub.add_parser("play", help="drive plain MuJoCo from a policy.onnx file alone (sim-to-sim)")
    p.add_argument("policy", type=Path, help="policy .onnx written by export")
    p.add_argument(
        "--task", type=Path, default=None, help="task file whose terrain to play on (default: the one the file names)"
    )
    p.add_argument("--video", type=Path, default=None, help="also render the rollout to this .mp4")
    p.add_argument(
        "--viewer",
        action="store_true",
        help="then replay the rollout in MuJoCo's native viewer (needs a display; space pauses, backspace restarts)",
    )
    p.set_defaults(func=cmd_play)


def cmd_play(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.export.sim2sim import play, task_of_policy
    from egohtr_rl.tasks import load_task

    if args.video is not None and args.video.suffix.lower() != ".mp4":
        raise InputError(args.video, "--video", "expected a .mp4 path")
    check_output_file(args.video, "--video")
    if args.task is None:
        args.task = task_of_policy(args.policy)
    load_task(args.task)  # a bad task file fails before the policy is loaded
    if args.viewer:
        # lazy: the native viewer only when asked for
        from egohtr_rl.viewer.native import check_display

        check_display()
    if args.video is not None:
        # lazy: the subcommand's own stack, imported once its arguments have been checked
        from egohtr_rl.render import check_renderer

        check_renderer()
    result = play(args.policy, args.task, args.video, keep_rollout=args.viewer)
    rollout = result.pop("rollout", None)
    print(json.dumps(result, indent=1))
    if rollout is not None:
        # lazy: the native viewer only when asked for
        from egohtr_rl.viewer.native import replay

        replay(rollout)
    return 0
