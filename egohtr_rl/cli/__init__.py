"""The ``egohtr-rl`` command: one subcommand per stage. Each module of this package defines its
stage's arguments and hands off to the stage's own code; this one builds the parser and turns user
mistakes into one line and exit status 2."""

from __future__ import annotations

import sys

from egohtr_rl.cache import enable_jax_compilation_cache
from egohtr_rl.cli import motion, policy, tasks, training, view
from egohtr_rl.cli.args import Parser
from egohtr_rl.errors import InputError
from egohtr_rl.quiet import quiet_third_party
from egohtr_rl.runner.queue import RunsFailed

EXIT_USER_ERROR = 2
DESCRIPTION = (
    "Human motion to Unitree G1 tracking experts: retarget, build terrains, train, evaluate, export. "
    "One subcommand per stage."
)


def build_parser() -> Parser:
    parser = Parser(prog="egohtr-rl", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (
        motion.add_retarget,
        view.add_view,
        motion.add_convert,
        motion.add_metrics,
        tasks.add_scene,
        tasks.add_task,
        tasks.add_suite,
        training.add_train,
        policy.add_eval,
        policy.add_export,
        training.add_ablate,
        policy.add_play,
    ):
        add(sub)
    return parser


def main(argv: list[str] | None = None, program: bool | None = None) -> int:
    """Run one subcommand; a user mistake prints one line and returns 2. As a program (``program``,
    by default when ``argv`` is None; ``train.py`` passes it) known third-party noise is filtered out
    of stderr, the XLA log lines of a warm compilation cache included."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exit_:  # usage errors (status 2) and --help (0)
        return exit_.code if isinstance(exit_.code, int) else EXIT_USER_ERROR
    enable_jax_compilation_cache()
    quiet_third_party(filter_native_stderr=argv is None if program is None else program)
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
