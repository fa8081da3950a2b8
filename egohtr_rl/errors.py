"""User-facing input errors: one line naming the file, the field and what was expected."""

from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """Bad user input. The CLI prints ``str(err)`` and exits with status 2, without a traceback."""

    def __init__(self, path: str | Path | None, field: str | None, problem: str):
        self.path = None if path is None else str(path)
        self.field = field
        self.problem = problem
        where = self.path or "<input>"
        if field:
            where += f": field '{field}'"
        super().__init__(f"{where}: {problem}")


class ConfigFieldError(ValueError):
    """A config value out of range, at ``field`` (its dotted path, e.g. ``env.pushes.interval_s``), where
    no file is known yet: a task file's loader turns it into an :class:`InputError` naming the file."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field, self.message = field, message
