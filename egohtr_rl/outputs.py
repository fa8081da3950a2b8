"""Check output paths before any work, so a bad one fails at once and nothing is left behind."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from egohtr_rl.errors import InputError


def _existing_parent(path: Path) -> Path:
    p = path.absolute().parent
    while not p.exists():
        p = p.parent
    return p


def _probe_writable(directory: Path, path: Path, option: str) -> None:
    """Create and remove a file in ``directory`` (works for root and read-only mounts alike)."""
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".egohtr-rl-probe.")
    except OSError as err:
        raise InputError(path, option, f"cannot write in {directory}: {err.strerror}") from None
    os.close(fd)
    os.unlink(tmp)


def check_output_file(path: Path | None, option: str) -> None:
    """``path`` can be written as a file: not a directory, not under an existing file, its nearest
    existing directory writable (missing directories are created on writing)."""
    if path is None:
        return
    path = Path(path)
    if path.is_dir():
        raise InputError(path, option, "is a directory; expected a file path")
    parent = _existing_parent(path)
    if not parent.is_dir():
        raise InputError(path, option, f"cannot create it: {parent} is a file, not a directory")
    _probe_writable(parent, path, option)


def check_output_dir(path: Path | None, option: str) -> None:
    """``path`` can be (re)written as a directory: not an existing file, nothing above it a file, writable."""
    if path is None:
        return
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(path, option, "is an existing file; expected a directory path")
    parent = _existing_parent(path)
    if not parent.is_dir():
        raise InputError(path, option, f"cannot create it: {parent} is a file, not a directory")
    _probe_writable(parent, path, option)  # the directory is built beside it, then renamed
