"""argparse pieces of the ``egohtr-rl`` command: range-checked number types and a one-line error."""

from __future__ import annotations

import argparse
import math
import sys

MAX_FPS = 1000.0  # Hz, any frame rate option
HUMAN_HEIGHT_M = (0.5, 3.0)  # --human-height bounds
MIN_PIXELS, MAX_PIXELS = 16, 4096  # video width and height (MuJoCo's offscreen buffer)


class Parser(argparse.ArgumentParser):
    """Shows defaults in ``--help``; a usage error is one line naming the option (exit status 2)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.ArgumentDefaultsHelpFormatter)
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
