"""Killing a training at a point the test chooses: the run stops itself (SIGSTOP) right after writing a
given checkpoint (``egohtr_rl.train.checkpoint.HALT_ENV``), the test waits for that stop, then kills it.
No race: a stopped process neither writes nor exits until it is killed."""

from __future__ import annotations

import time
from pathlib import Path

from egohtr_rl.train.checkpoint import HALT_ENV


def halt_env(env: dict, step: int, run: str | None = None) -> dict:
    """``env`` with the halt set: every run (or the run directory named ``run``) stops after checkpoint ``step``."""
    return dict(env, **{HALT_ENV: f"{step}@{run}" if run else str(step)})


def without_halt(env: dict) -> dict:
    return {k: v for k, v in env.items() if k != HALT_ENV}


def is_stopped(pid: int) -> bool:
    """Whether process ``pid`` is stopped by a signal (state ``T`` in /proc/PID/stat)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] == "T"


def wait_stopped(pids, timeout_s: float, alive=lambda: True) -> int | None:
    """The first of ``pids()`` (a callable: the candidates now) seen stopped within ``timeout_s``; None if
    none was, or once ``alive()`` is false (what should stop has exited instead)."""
    deadline = time.time() + timeout_s
    while time.time() < deadline and alive():
        for pid in pids():
            if is_stopped(pid):
                return pid
        time.sleep(0.2)
    return None
