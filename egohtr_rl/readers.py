"""Read binary inputs (``.npy``, ``.npz``, pickles) whole, turning any corruption into an ``InputError``."""

from __future__ import annotations

import pickle
import zipfile
import zlib
from pathlib import Path

import numpy as np

from egohtr_rl.errors import InputError

NPY_MAGIC = b"\x93NUMPY"
ZIP_MAGIC = b"PK\x03\x04"
_CORRUPT = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, KeyError)


def head(path: str | Path, n: int = 16) -> bytes:
    """The first ``n`` bytes of an existing file (``InputError`` if it is missing or unreadable)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, None, "file not found" if not path.exists() else "expected a file, got a directory")
    try:
        with open(path, "rb") as f:
            return f.read(n)
    except OSError as err:
        raise InputError(path, None, f"cannot read: {err.strerror}") from None


def load_npy(path: str | Path, what: str = "NumPy array") -> np.ndarray:
    """A ``.npy`` array, read whole."""
    magic = head(path)
    if not magic:
        raise InputError(path, None, f"empty file (expected a {what})")
    if not magic.startswith(NPY_MAGIC):
        raise InputError(path, None, f"not a .npy file (expected a {what})")
    try:
        return np.load(path, allow_pickle=False)
    except _CORRUPT as err:
        raise InputError(path, None, f"corrupt or truncated .npy file: {err}") from None


def load_npz(path: str | Path, what: str = "npz archive") -> dict[str, np.ndarray]:
    """Every array of a ``.npz`` archive, read whole (a truncated member fails here, not later)."""
    magic = head(path)
    if not magic:
        raise InputError(path, None, f"empty file (expected a {what})")
    if not magic.startswith(ZIP_MAGIC):
        raise InputError(path, None, f"not an .npz archive (expected a {what})")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except _CORRUPT as err:
        raise InputError(path, None, f"corrupt or truncated .npz archive: {err}") from None


def npz_keys(path: str | Path) -> set[str] | None:
    """The array names of an ``.npz`` archive, or None if the file is not a readable one."""
    if not head(path, 4).startswith(ZIP_MAGIC):
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            return set(data.files)
    except _CORRUPT:
        return None


def load_pickle(path: str | Path, what: str) -> object:
    """A pickle written by this tool (trusted content), any decoding failure an ``InputError``."""
    if not head(path):
        raise InputError(path, None, f"empty file (expected a {what})")
    try:
        with open(path, "rb") as f:
            return pickle.load(f)
    except Exception as err:  # unpickling garbage raises almost any type
        raise InputError(path, None, f"corrupt or truncated {what}: {type(err).__name__}: {err}") from None
