"""Which G1 layout a motion file holds, from one read of its bytes: this project's npz, holosoma/OmniRetarget
npz, GMR pickle or LAFAN1-G1 CSV. A human motion file or an unknown npz is an ``InputError``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egohtr_rl.errors import InputError
from egohtr_rl.g1motion.peer_formats import is_holosoma_npz
from egohtr_rl.motion.kinds import HUMAN_KINDS, kind_of, not_robot_motion
from egohtr_rl.readers import ZIP_MAGIC, npz_arrays, read_bytes

PICKLE_MAGIC = b"\x80"
FORMATS = {
    "project_npz": "this project's G1 npz",
    "holosoma_npz": "holosoma/OmniRetarget npz",
    "gmr_pickle": "GMR pickle",
    "lafan_csv": "LAFAN1-G1 CSV",
}


@dataclass(frozen=True)
class G1File:
    """A G1 motion file read once: its layout, its bytes and, for an npz, its arrays."""

    path: Path
    format: str  # a key of FORMATS
    data: bytes
    arrays: dict[str, np.ndarray] | None  # npz layouts only


def read_g1_file(path: str | Path, command: str = "convert") -> G1File:
    """The file at ``path`` and its layout, from its bytes and array shapes; a human or unknown file is
    an ``InputError`` (naming ``command``)."""
    path = Path(path)
    data = read_bytes(path, "G1 motion file")
    if data.startswith(PICKLE_MAGIC):
        return G1File(path, "gmr_pickle", data, None)
    arrays = npz_arrays(data, path, "G1 motion npz") if data.startswith(ZIP_MAGIC) else None
    kind = kind_of(data[:16], None if arrays is None else set(arrays))
    if kind in HUMAN_KINDS:
        raise InputError(path, None, not_robot_motion(path, kind, command))
    if arrays is None:
        return G1File(path, "lafan_csv", data, None)
    if is_holosoma_npz(arrays):
        return G1File(path, "holosoma_npz", data, arrays)
    if "joint_pos" in arrays and "body_pos_w" in arrays:
        return G1File(path, "project_npz", data, arrays)
    raise InputError(
        path,
        "joint_pos",
        f"expected joint_pos of 29 (this project) or 7 + 29 (holosoma) columns; arrays {sorted(arrays)}",
    )


def detect_format(path: str | Path) -> str:
    """A key of ``FORMATS`` (see ``read_g1_file``)."""
    return read_g1_file(path).format
