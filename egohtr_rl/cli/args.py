"""argparse pieces of the ``egohtr-rl`` command: range-checked number types and a one-line error."""

from __future__ import annotations

import argparse
import math
import sys

from egohtr_rl.errors import InputError

MAX_FPS = 1000.0  # Hz, any frame rate option
HUMAN_HEIGHT_M = (0.5, 3.0)  # --human-height bounds
MIN_PIXELS, MAX_PIXELS = 16, 4096  # video width and height (MuJoCo's offscreen buffer)


class DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """Adds an option's default to its help unless there is none to show (None, False, an empty list:
    a flag or an option that is off unless given) or the help already says it."""

    def _get_help_string(self, action):
        shown = not (action.default is None or action.default is False or action.default == [])  # 0 is shown
        if not shown or "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """Shows defaults in ``--help``; a usage error is one line naming the option (exit status 2)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", DefaultsHelp)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        sys.exit(2)


def number(
    lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, integer: bool = False, unit: str = ""
):
    """An argparse ``type``: a finite number (``integer``: an int) in [lo, hi] ((lo, hi] if ``lo_open``)."""
    kind = "an integer" if integer else "a number"
    bounds = []
    if lo is not None:
        bounds.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        bounds.append(f"<= {hi:g}")
    expected = kind + (" " + " and ".join(bounds) if bounds else "") + (f" ({unit})" if unit else "")

    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got '{text}'") from None
        if (
            not math.isfinite(value)
            or (lo is not None and (value <= lo if lo_open else value < lo))
            or (hi is not None and value > hi)
        ):
            raise argparse.ArgumentTypeError(f"expected {expected}, got '{text}'")
        return value

    parse.__name__ = kind  # argparse names the type in its own messages
    return parse


def number_list(lo: float = 0.0, unit: str = ""):
    """Comma-separated finite numbers, each >= ``lo``."""
    one = number(lo, unit=unit)

    def parse(text: str):
        try:
            values = [one(s) for s in text.split(",")]
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers >= {lo:g}, got '{text}'") from None
        return values

    return parse


def add_human_options(p: argparse.ArgumentParser) -> None:
    """How to read a human motion and retarget it (``retarget`` and ``view HUMAN --skeleton``)."""
    p.add_argument(
        "--fps",
        type=number(0, MAX_FPS, lo_open=True, unit="Hz"),
        default=None,
        help="input frame rate, if the file does not carry one",
    )
    p.add_argument(
        "--out-fps", type=number(0, MAX_FPS, lo_open=True, unit="Hz"), default=50.0, help="output frame rate"
    )
    p.add_argument(
        "--unit", default="auto", choices=["auto", "m", "cm", "mm", "inch", "cmu"], help="length unit of the input"
    )
    p.add_argument("--up", default="auto", choices=["auto", "z", "y"], help="up axis of the input")
    p.add_argument(
        "--terrain-scale",
        default="scaled",
        choices=["scaled", "real"],
        help="scale the terrain with the human (as in the paper) or keep it at real size",
    )
    p.add_argument(
        "--heading-deg",
        type=number(-360, 360, unit="degrees"),
        default=None,
        help="initial facing direction; default keeps the input's",
    )
    p.add_argument(
        "--human-height",
        type=number(*HUMAN_HEIGHT_M, unit="m"),
        default=None,
        help="subject height; default from bone lengths",
    )
    p.add_argument("--fill-nan", action="store_true", help="interpolate non-finite frames instead of rejecting them")
    p.add_argument("--smplx-model", default=None, help="directory of the licensed SMPL-X model files")


def human_load_options(args):
    """The ``LoadOptions`` of ``add_human_options``' arguments."""
    # lazy: the motion readers only once the arguments are parsed
    from egohtr_rl.motion.load import LoadOptions

    return LoadOptions(fps=args.fps, unit=args.unit, up=args.up, fill_nan=args.fill_nan, smplx_model=args.smplx_model)


def retarget_options(args):
    """The ``RetargetOptions`` of ``add_human_options``' arguments."""
    # lazy: the retarget stack only once the arguments are parsed
    from egohtr_rl.retarget.pipeline import RetargetOptions

    return RetargetOptions(
        fps_out=args.out_fps,
        human_height_m=args.human_height,
        terrain_scale=args.terrain_scale,
        heading_deg=args.heading_deg,
    )


def set_overrides(values: list[str]) -> dict:
    """``--set SECTION.KEY=VALUE`` options as the nested overrides dict; a malformed one is an
    ``InputError`` naming ``--set``."""
    # lazy: the parser's imports stay light
    from egohtr_rl.train.presets import parse_set

    try:
        return parse_set(values)
    except ValueError as err:
        raise InputError(None, "--set", str(err)) from None
