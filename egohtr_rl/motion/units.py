"""Length units and up axes: explicit options with checked detection."""

from __future__ import annotations

import numpy as np

from egohtr_rl.errors import InputError

# metres per unit; CMU/cgspeed BVH: 1 unit = 1/0.45 inch (CMU mocap documentation).
METRES_PER_UNIT = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}
# Plausible standing human heights (sole to head joint, which is below the head top), metres.
HUMAN_HEIGHT_RANGE_M = (1.0, 2.3)

# y-up -> z-up: rotate +90 deg about x (x stays, y becomes z, z becomes -y).
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def detect_unit(height_in_units: float, source: str, field: str = "unit") -> str:
    """The unit whose conversion makes ``height_in_units`` a plausible human height."""
    lo, hi = HUMAN_HEIGHT_RANGE_M
    fits = [u for u, k in METRES_PER_UNIT.items() if lo <= height_in_units * k <= hi]
    if len(fits) == 1:
        return fits[0]
    if not fits:
        raise InputError(
            source,
            field,
            f"skeleton height {height_in_units:.3g} (file units) fits no unit {list(METRES_PER_UNIT)}; "
            "is this a human skeleton? pass --unit",
        )
    raise InputError(source, field, f"skeleton height {height_in_units:.3g} is ambiguous between {fits}; pass --unit")


def check_unit(unit: str, source: str) -> str:
    if unit not in METRES_PER_UNIT:
        raise InputError(source, "unit", f"unknown unit '{unit}', expected one of {['auto', *METRES_PER_UNIT]}")
    return unit


def check_height(height_m: float, source: str, unit: str) -> None:
    lo, hi = HUMAN_HEIGHT_RANGE_M
    if not lo <= height_m <= hi:
        raise InputError(
            source,
            "unit",
            f"skeleton height {height_m:.3f} m in unit '{unit}' is implausible (expected {lo}-{hi} m)",
        )


def detect_up(extent_by_axis: np.ndarray, source: str) -> str:
    """'y' or 'z' from the absolute head-minus-foot extent per axis (x, y, z) of a rest pose."""
    axis = int(np.argmax(np.abs(extent_by_axis)))
    if axis == 0:
        raise InputError(source, "up", "the skeleton's long axis is x; pass --up y or --up z")
    return "yz"[axis - 1]


def up_matrix(up: str, source: str) -> np.ndarray:
    if up == "z":
        return np.eye(3)
    if up == "y":
        return Y_UP_TO_Z_UP
    raise InputError(source, "up", f"unknown up axis '{up}', expected auto, y or z")
