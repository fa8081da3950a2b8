"""One run as a child process: ``python -m egohtr_rl.runner.run_one RUN_DIR``, its environment, its
log and what its exit status means.

The same launcher serves the local queue (one child per device slot) and a Ray task (one child per
task, on whichever node Ray placed it). The child dies with the process that started it (Linux
``PR_SET_PDEATHSIG``, set by the child itself: ``die_with_parent``), so a queue or a Ray worker that is
killed never leaves a run writing into a directory that its retry is about to resume from.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from egohtr_rl.runner.spec import RunSpec, write_spec

# The child's exit status for a user mistake in its inputs (``egohtr_rl.cli.EXIT_USER_ERROR``).
EXIT_INPUT_ERROR = 2
# Where a run's child records the node that trained it (``eval.json``'s ``node``).
NODE_ENV = "EGOHTR_RL_NODE"
# A packed run's share of its GPU's memory: the 0.9 that JAX may take, split by the share.
GPU_MEMORY_FRACTION = 0.9
# The pid of the process that started a run's child (``die_with_parent``).
PARENT_ENV = "EGOHTR_RL_PARENT_PID"
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def node_name() -> str:
    """This process's node as results rows record it: ``$EGOHTR_RL_NODE``, else the host name."""
    return os.environ.get(NODE_ENV) or socket.gethostname()


def child_env(env: dict, device: str, gpu_share: float = 1.0, node: str | None = None) -> dict:
    """The environment of a run on ``device``: CUDA device ids (comma-separated), "cpu" (a local slot
    on a machine without GPUs: JAX picks its platform) or "none" (a cluster run given no GPU: the
    GPUs are hidden, so that it never takes one of a GPU node's).

    ``gpu_share`` < 1 (several runs per GPU: ``--runs-per-device``, or ``--gpus-per-run 0.25`` on a
    cluster) caps JAX's memory at that share of the 90 % it takes alone and has JAX allocate as it goes
    rather than take its cap up front: MJX-Warp allocates outside JAX's pool, so five runs that each
    preallocated 18 % of an H200 left the Warp buffers of four of them out of memory (2026-12-22).
    """
    env = dict(env)
    if device == "none":
        env["CUDA_VISIBLE_DEVICES"] = ""
        env["JAX_PLATFORMS"] = "cpu"
    elif device != "cpu":
        env["CUDA_VISIBLE_DEVICES"] = device
        if gpu_share < 1.0:
            env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{GPU_MEMORY_FRACTION * gpu_share:.3f}")
            env.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    if node is not None:
        env[NODE_ENV] = node
    return env


def die_with_parent() -> None:
    """In a run's child: be killed when the process that started it dies (Linux; a no-op elsewhere or
    outside a queue). Exits at once if that process is already gone."""
    parent = os.environ.get(PARENT_ENV)
    if parent is None or not sys.platform.startswith("linux"):
        return
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != int(parent):  # it died before the line above
        os._exit(128 + signal.SIGKILL)


def start_run(run_dir: Path, spec: RunSpec, env: dict, where: str) -> subprocess.Popen:
    """Start ``spec`` in ``run_dir`` (its spec written, its output appended to ``log.txt`` after a
    ``--- <time> start on <where>`` line)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    write_spec(run_dir, spec)
    with open(run_dir / "log.txt", "a") as log:
        log.write(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} start on {where}\n")
        log.flush()
        cmd = [sys.executable, "-m", "egohtr_rl.runner.run_one", str(run_dir)]
        env = env | {PARENT_ENV: str(os.getpid())}
        return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)


def last_error_line(run_dir: Path) -> str:
    """The child's one-line error (``... error: ...``) from the end of its log, or ""."""
    try:
        lines = (run_dir / "log.txt").read_text(errors="replace").splitlines()
    except OSError:
        return ""
    for line in reversed(lines[-50:]):
        if "error:" in line:
            return line.strip()
    return ""


def exit_reason(run_dir: Path, returncode: int) -> str:
    """Why a run's child ended: "exit 2: <its error line>", "killed by SIGKILL", "exit 1 (see log.txt)"."""
    if returncode < 0:
        return f"killed by {signal.Signals(-returncode).name}"
    if returncode == EXIT_INPUT_ERROR and (line := last_error_line(run_dir)):
        return f"exit {returncode}: {line}"
    return f"exit {returncode}, see {run_dir / 'log.txt'}"
