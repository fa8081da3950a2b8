"""Results of a queue's runs that outlive their run directories (a GPU machine's disk does not).

One file pair per finished run in ``<store>/runs/``: ``<run>.json`` (its results row, keyed by the
run's arguments) and ``<run>.csv`` (its SR curve). Meant to be committed (``docs/results/...``): a
later ``train`` or ``ablate`` with the same arguments skips every run stored here, and a run whose
arguments changed (steps, budget, overrides) is trained again.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

from egohtr_rl.atomic import write_csv, write_json
from egohtr_rl.runner.spec import RunSpec


def run_key(spec: RunSpec) -> str:
    """A digest of the run's arguments; the task by file name, so a clone elsewhere matches."""
    args = asdict(spec) | {"task": Path(spec.task).name}
    return hashlib.sha1(json.dumps(args, sort_keys=True, default=str).encode()).hexdigest()[:16]


class ResultStore:
    def __init__(self, root: Path):
        self.root = Path(root)
        self.runs_dir = self.root / "runs"

    def get(self, spec: RunSpec) -> dict | None:
        """The stored results row of ``spec``, or None (never stored, or stored with other arguments)."""
        path = self.runs_dir / f"{spec.name}.json"
        try:
            row = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        if not isinstance(row, dict) or row.pop("key", None) != run_key(spec):
            return None
        return row

    def put(self, spec: RunSpec, row: dict, curve: dict[str, list]) -> None:
        """Store ``row`` and the SR ``curve`` (columns of equal length, e.g. env_steps, success_rate)."""
        columns = list(curve)
        write_csv(self.runs_dir / f"{spec.name}.csv", columns, [dict(zip(columns, values)) for values in zip(*curve.values())])
        write_json(self.runs_dir / f"{spec.name}.json", row | {"key": run_key(spec)})
