"""Strict reading of the tool's structured files (task and map TOML, a run's config.json).

``Table`` wraps one parsed table with the file it came from and its dotted place in that file.
Every accessor checks the type (and range) of one key and raises ``InputError`` naming file, key and
what was expected; ``only`` rejects unknown keys with a close-match suggestion.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
import typing
from pathlib import Path
from typing import Iterable

from egohtr_rl.errors import InputError

REQUIRED = object()


def suggestion(key: str, allowed: Iterable[str]) -> str:
    """`` (did you mean `x`?)`` for the closest allowed name, or ``""``."""
    close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.6)
    return f" (did you mean `{close[0]}`?)" if close else ""


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class Table:
    """One table of a file: ``raw`` dict, the file's ``path``, its dotted place ``where`` ('' = top)."""

    def __init__(self, raw: dict, path: str | Path, where: str = "", what: str = "file"):
        self.raw = raw
        self.path = str(path)
        self.where = where
        self.what = what

    def field(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def error(self, key: str | None, problem: str) -> InputError:
        return InputError(self.path, self.field(key) if key is not None else (self.where or None), problem)

    def __contains__(self, key: str) -> bool:
        return key in self.raw

    def keys(self):
        return self.raw.keys()

    def only(self, allowed: Iterable[str]) -> "Table":
        """Raise on the first key not in ``allowed``; returns self."""
        allowed = list(allowed)
        for key in self.raw:
            if key not in allowed:
                raise self.error(key, f"unknown key{suggestion(key, allowed)}; expected one of {allowed}")
        return self

    def _get(self, key: str, default, expected: str):
        if key in self.raw:
            return self.raw[key]
        if default is REQUIRED:
            raise self.error(key, f"required: {expected}")
        return default

    def string(self, key: str, default=REQUIRED, choices: Iterable[str] | None = None) -> str | None:
        v = self._get(key, default, "a string")
        if key not in self.raw:
            return v
        if not isinstance(v, str):
            raise self.error(key, f"expected a string, got {v!r}")
        if choices is not None and v not in (choices := list(choices)):
            raise self.error(key, f"expected one of {choices}, got '{v}'{suggestion(v, choices)}")
        return v

    def number(
        self,
        key: str,
        default=REQUIRED,
        minimum: float | None = None,
        positive: bool = False,
        integer: bool = False,
        unit: str = "",
    ):
        """A finite number (``integer``: an int), >= ``minimum`` or > 0 when ``positive``."""
        kind = "an integer" if integer else "a number"
        if positive:
            kind += " > 0"
        elif minimum is not None:
            kind += f" >= {minimum:g}"
        if unit:
            kind += f" ({unit})"
        v = self._get(key, default, kind)
        if key not in self.raw:
            return v
        ok = isinstance(v, int) and not isinstance(v, bool) if integer else _is_number(v) and math.isfinite(v)
        if not ok or (positive and v <= 0) or (minimum is not None and v < minimum):
            raise self.error(key, f"expected {kind}, got {v!r}")
        return v

    def boolean(self, key: str, default=REQUIRED) -> bool:
        v = self._get(key, default, "true or false")
        if key in self.raw and not isinstance(v, bool):
            raise self.error(key, f"expected true or false, got {v!r}")
        return v

    def vector(self, key: str, length: int, default=REQUIRED) -> tuple[float, ...]:
        """A list of exactly ``length`` finite numbers."""
        v = self._get(key, default, f"a list of {length} numbers")
        if key not in self.raw:
            return v
        if not isinstance(v, list) or len(v) != length or not all(_is_number(x) and math.isfinite(x) for x in v):
            raise self.error(key, f"expected a list of {length} numbers, got {v!r}")
        return tuple(float(x) for x in v)

    def names(self, key: str, default=REQUIRED, single_ok: bool = False) -> tuple[str, ...]:
        """A non-empty list of strings (or one string when ``single_ok``)."""
        expected = "a string or a list of strings" if single_ok else "a list of strings"
        v = self._get(key, default, expected)
        if key not in self.raw:
            return v
        if single_ok and isinstance(v, str):
            return (v,)
        if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
            raise self.error(key, f"expected {expected}, got {v!r}")
        return tuple(v)

    def table(self, key: str, required: bool = False) -> "Table":
        """The sub-table ``key`` (an empty one when absent and not ``required``)."""
        v = self._get(key, REQUIRED if required else {}, "a table")
        if not isinstance(v, dict):
            raise self.error(key, f"expected a table ([{self.field(key)}]), got {v!r}")
        return Table(v, self.path, self.field(key), self.what)

    def tables(self, key: str) -> list["Table"]:
        """An array of tables (``[[key]]``); empty when absent."""
        v = self.raw.get(key, [])
        if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
            raise self.error(key, f"expected an array of tables ([[{self.field(key)}]]), got {v!r}")
        return [Table(x, self.path, f"{self.field(key)}[{i}]", self.what) for i, x in enumerate(v)]


def _read_text(path: Path, what: str) -> str:
    if not path.is_file():
        raise InputError(
            path, None, f"{what} not found" if not path.exists() else f"expected a {what}, got a directory"
        )
    try:
        return path.read_text()
    except UnicodeDecodeError:
        raise InputError(path, None, f"not a text file (expected a {what})") from None
    except OSError as err:
        raise InputError(path, None, f"cannot read {what}: {err.strerror}") from None


def load_toml(path: str | Path, what: str) -> Table:
    """The top-level table of a TOML file; a missing, unreadable or invalid file is an ``InputError``."""
    path = Path(path)
    try:
        return Table(tomllib.loads(_read_text(path, what)), path, "", what)
    except tomllib.TOMLDecodeError as err:
        raise InputError(path, None, f"not valid TOML ({what}): {err}") from None


def load_json_object(path: str | Path, what: str) -> Table:
    """The top-level object of a JSON file; empty, garbage or a non-object is an ``InputError``."""
    path = Path(path)
    text = _read_text(path, what)
    if not text.strip():
        raise InputError(path, None, f"empty file (expected a {what})")
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as err:
        raise InputError(path, None, f"not valid JSON ({what}): {err}") from None
    if not isinstance(raw, dict):
        raise InputError(path, None, f"expected a JSON object ({what}), got {type(raw).__name__}")
    return Table(raw, path, "", what)


def override_dataclass(obj, table: Table):
    """A copy of the frozen dataclass ``obj`` with the keys of ``table`` replaced, each checked against
    the field's type (nested dataclasses are sub-tables; tuples are lists of their element type)."""
    hints = typing.get_type_hints(type(obj))
    names = [f.name for f in dataclasses.fields(obj)]
    table.only(names)
    changes = {}
    for key in table.keys():
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            changes[key] = override_dataclass(current, table.table(key))
        elif isinstance(current, bool):
            changes[key] = table.boolean(key)
        elif isinstance(current, int):
            changes[key] = table.number(key, integer=True)
        elif isinstance(current, float):
            changes[key] = float(table.number(key))
        elif isinstance(current, tuple):
            changes[key] = _tuple(table, key, hints[key])
        else:
            changes[key] = table.string(key)
    return dataclasses.replace(obj, **changes)


def _tuple(table: Table, key: str, hint) -> tuple:
    args = typing.get_args(hint)
    variable = len(args) == 2 and args[1] is Ellipsis
    element = args[0]
    v = table.raw[key]
    if element is str:
        if not isinstance(v, (list, tuple)) or not v or not all(isinstance(x, str) and x for x in v):
            raise table.error(key, f"expected a non-empty list of names, got {v!r}")
        return tuple(v)
    kind = "integers" if element is int else "numbers"
    expected = f"a list of {kind}" if variable else f"a list of {len(args)} {kind}"
    ok_element = (
        (lambda x: isinstance(x, int) and not isinstance(x, bool))
        if element is int
        else (lambda x: _is_number(x) and math.isfinite(x))
    )
    if (
        not isinstance(v, (list, tuple))
        or not all(ok_element(x) for x in v)
        or (not variable and len(v) != len(args))
        or (variable and not v)
    ):
        raise table.error(key, f"expected {expected}, got {v!r}")
    return tuple(element(x) for x in v)
