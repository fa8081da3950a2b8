"""What the queue tests share: a task file over the flat demo clip, a run's session starts, and the run
processes training in a run directory (the CLI command: ``tests.conftest.cli``)."""

from __future__ import annotations

import time
from pathlib import Path

from tests.conftest import DEMO


def write_task(path: Path, name: str, mesh: str | None = None) -> Path:
    terrain = f'\n[terrain]\nmesh = "{mesh}"\n' if mesh else ""
    path.write_text(f'name = "{name}"\n[motion]\nreference = "{DEMO / "flat_cmu_01_01_g1.npz"}"\n{terrain}')
    return path


def starts(run_dir: Path) -> list[str]:
    return [line for line in (run_dir / "log.txt").read_text().splitlines() if line.startswith("--- ")]


def run_processes(run_dir: Path) -> set[int]:
    """The pids of the run processes (``runner.run_one``) training in ``run_dir``."""
    found = set()
    for entry in Path("/proc").iterdir():
        try:
            args = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"egohtr_rl.runner.run_one" in args and str(run_dir).encode() in args:
            found.add(int(entry.name))
    return found


def gone(pids: set[int], timeout_s: float) -> bool:
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if not any(Path(f"/proc/{p}").exists() for p in pids):
            return True
        time.sleep(0.2)
    return False
