"""Results of a queue's runs that outlive their run directories (a GPU machine's disk does not).

One file pair per finished run in ``<store>/runs/``: ``<run>.json`` (its ``RunResult`` row, keyed by
the run's arguments) and ``<run>.csv`` (its SR curve). Meant to be committed (``docs/results/...``): a
later ``train`` or ``ablate`` with the same arguments skips every run stored here, and a run whose
arguments changed (steps, budget, overrides, substitute clip) is trained again.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

from egohtr_rl.atomic import write_csv, write_json
from egohtr_rl.runner.results import RunResult
from egohtr_rl.runner.spec import RunSpec

# Rows without "format" are from before the one results vocabulary (``max_sr``, ``conv_steps``,
# ``curve_steps``...; run keys over the old RunSpec fields): they match no run of today and are retrained.
STORE_FORMAT = 2


def run_key(spec: RunSpec) -> str:
    """A digest of the run's arguments; the task and a substitute clip by file name, so that a clone
    elsewhere matches."""
    args = asdict(spec) | {"task": Path(spec.task).name, "reference": spec.reference and Path(spec.reference).name}
    return hashlib.sha1(json.dumps(args, sort_keys=True, default=str).encode()).hexdigest()[:16]


class ResultStore:
    def __init__(self, root: Path):
        self.root = Path(root)
        self.runs_dir = self.root / "runs"

    def _stored(self) -> list[tuple[Path, dict]]:
        """(file, row) of every readable JSON object under ``runs/``, by file name."""
        stored = []
        for path in sorted(self.runs_dir.glob("*.json")):
            try:
                row = json.loads(path.read_text())
            except (OSError, ValueError):
                continue
            if isinstance(row, dict):
                stored.append((path, row))
        return stored

    def legacy_rows(self) -> list[Path]:
        """Rows written by an earlier release (no ``format``), which no run matches any more."""
        return [path for path, row in self._stored() if "format" not in row]

    def tasks(self) -> set[str]:
        """The task names of the rows stored here (of any release; unreadable files are skipped)."""
        return {row["task"] for _, row in self._stored() if isinstance(row.get("task"), str)}

    def get(self, spec: RunSpec) -> RunResult | None:
        """The stored row of ``spec``, or None (never stored, stored with other arguments or by an
        earlier release)."""
        path = self.runs_dir / f"{spec.name}.json"
        try:
            row = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        return _result(row, run_key(spec)) if isinstance(row, dict) else None

    def rows(self) -> list[RunResult]:
        """Every row of this release stored here, by run name (rows of other releases are left out)."""
        return [r for _, row in self._stored() if (r := _result(row)) is not None]

    def put(self, spec: RunSpec, row: RunResult) -> None:
        """Store ``row`` and its SR curve (``<run>.csv``: env_steps, wall_s, success_rate)."""
        curve = row.curve()
        columns = list(curve)
        write_csv(
            self.runs_dir / f"{spec.name}.csv", columns, [dict(zip(columns, values)) for values in zip(*curve.values())]
        )
        write_json(self.runs_dir / f"{spec.name}.json", row.to_dict() | {"key": run_key(spec), "format": STORE_FORMAT})


def _result(row: dict, key: str | None = None) -> RunResult | None:
    """A stored row as a ``RunResult``: None if it is of another release, or (with ``key``) of a run
    with other arguments."""
    row = dict(row)
    if row.pop("format", None) != STORE_FORMAT or (row.pop("key", None) != key and key is not None):
        return None
    try:
        return RunResult.from_dict(row)
    except TypeError:  # hand-edited or from a newer release: train it again rather than guess
        return None
