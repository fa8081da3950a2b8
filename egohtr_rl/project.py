"""Paths as records name them: relative to the project root when inside it, so that a run directory or a
policy file made in one checkout reads the same inputs in another checkout, at any path, on any machine."""

from __future__ import annotations

from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parent.parent


def project_root() -> Path | None:
    """The checkout this package runs from (the folder holding ``egohtr_rl/`` and ``pyproject.toml``);
    None for an installed copy, whose records keep absolute paths."""
    return _CHECKOUT if (_CHECKOUT / "pyproject.toml").is_file() else None


def recorded_path(path: str | Path) -> str:
    """``path`` as a record names it: relative to the project root (POSIX separators) when inside it,
    else absolute."""
    absolute = Path(path).resolve()
    root = project_root()
    if root is not None and absolute.is_relative_to(root):
        return absolute.relative_to(root).as_posix()
    return str(absolute)


def resolve_recorded(recorded: str | Path) -> Path:
    """A recorded path on this machine: a relative one against this checkout's root (the working
    directory for an installed copy); an absolute one as it is."""
    path = Path(recorded)
    if path.is_absolute():
        return path
    return (project_root() or Path.cwd()) / path


def where_recorded(recorded: str | Path) -> str:
    """How an error names where a recorded path points: the path and, for a relative one, the root."""
    path = Path(recorded)
    if path.is_absolute():
        return str(path)
    root = project_root()
    return f"{path.as_posix()} (relative to {f'the project root {root}' if root else 'the working directory'})"
