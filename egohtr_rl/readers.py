"""Read binary inputs (``.npy``, ``.npz``, pickles) whole, turning any corruption into an ``InputError``."""

from __future__ import annotations

import io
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


def read_bytes(path: str | Path, what: str) -> bytes:
    """The whole file, read once (``InputError`` if it is missing, unreadable or empty)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, None, "file not found" if not path.exists() else "expected a file, got a directory")
    try:
        data = path.read_bytes()
    except OSError as err:
        raise InputError(path, None, f"cannot read: {err.strerror}") from None
    if not data:
        raise InputError(path, None, f"empty file (expected a {what})")
    return data


def npz_arrays(data: bytes, src: str | Path, what: str = "npz archive") -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` archive held in ``data`` (the bytes of ``src``)."""
    if not data.startswith(ZIP_MAGIC):
        raise InputError(src, None, f"not an .npz archive (expected a {what})")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as archive:
            return {k: archive[k] for k in archive.files}
    except _CORRUPT as err:
        raise InputError(src, None, f"corrupt or truncated .npz archive: {err}") from None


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
    return npz_arrays(read_bytes(path, what), path, what)


def npz_keys(path: str | Path) -> set[str] | None:
    """The array names of an ``.npz`` archive, or None if the file is not a readable one."""
    if not head(path, 4).startswith(ZIP_MAGIC):
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            return set(data.files)
    except _CORRUPT:
        return None


# What a data pickle may reconstruct: NumPy arrays, dtypes and scalars (NumPy 1 and 2 module names).
DATA_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("collections", "OrderedDict"),
}


def restricted_pickle(
    data: bytes, src: str | Path, what: str, allowed: set[tuple[str, str]], allowed_text: str
) -> object:
    """Unpickle ``data`` (the bytes of ``src``) building only the ``allowed`` (module, name) globals:
    a pickle that would build anything else (and so could run code) is an ``InputError`` before it is
    built, saying ``allowed_text``."""

    class Refused(pickle.UnpicklingError):
        pass

    class Restricted(pickle.Unpickler):
        def find_class(self, module: str, name: str):
            if (module, name) in allowed:
                return super().find_class(module, name)
            raise Refused(f"refusing to load {module}.{name}: {allowed_text}")

    try:
        return Restricted(io.BytesIO(data)).load()
    except Refused as err:
        raise InputError(src, None, f"not a {what} this tool reads: {err}") from None
    except Exception as err:  # unpickling garbage raises almost any type
        raise InputError(src, None, f"corrupt or truncated {what}: {type(err).__name__}: {err}") from None


def data_pickle(data: bytes, src: str | Path, what: str) -> object:
    """A pickle of plain data (dicts, lists, strings, numbers, NumPy arrays) held in ``data``."""
    return restricted_pickle(
        data, src, what, DATA_GLOBALS, "only NumPy arrays, numbers, strings, lists and dicts are read"
    )
