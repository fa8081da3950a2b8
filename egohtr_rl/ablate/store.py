"""A sweep's results that outlive its run directories (a GPU machine's disk does not).

One file pair per finished run in ``<store>/runs/``: ``<run>.json`` (its results row, keyed by the
run's arguments) and ``<run>.csv`` (its SR curve). Meant to be committed (``docs/results/ablations/
<sweep>/``): a later ``ablate`` with the same arguments skips every run stored here, and a run whose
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

    def put(self, spec: RunSpec, row: dict) -> None:
        write_csv(self.runs_dir / f"{spec.name}.csv", ("env_steps", "success_rate"), [
            {"env_steps": s, "success_rate": sr} for s, sr in zip(row["curve_steps"], row["curve_sr"])
        ])  # fmt: skip
        write_json(self.runs_dir / f"{spec.name}.json", row | {"key": run_key(spec)})
