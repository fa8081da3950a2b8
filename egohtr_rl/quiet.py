"""Keep known third-party noise out of the command's output, and nothing else.

- ``mujoco.mjx`` prints "Failed to import warp: No module named 'warp'" (and the same for
  mujoco_warp) on import when the optional ``warp`` package is absent: those two lines are dropped;
  any other failure to import warp is still printed.
- XLA:CPU logs an "E" line per cached executable on every load from the persistent compilation
  cache, because its host check counts LLVM tuning flags (+prefer-no-gather/+prefer-no-scatter) as CPU
  features (openxla/xla#44565). The cache directory is keyed by the host's CPU (``cache.py``), so
  such lines are false alarms; as a program, the command drops exactly those lines from stderr.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.abc
import importlib.util
import io
import os
import re
import sys
import threading

WARP_MODULE = "mujoco.mjx.warp"
_WARP_ABSENT = re.compile(r"^Failed to import (mujoco_)?warp: No module named '?warp'?$")
_XLA_FALSE_ALARMS = (
    # the cpu_aot_loader line names only tuning flags as unsupported
    re.compile(
        rb"cpu_aot_loader\.cc:\d+\] Loading XLA:CPU AOT result\. Target machine feature \+prefer-no-(gather|scatter) "
        rb"is not"
    ),
    re.compile(
        rb"pjrt_executable\.cc:\d+\] Assume version compatibility\. PjRt-IFRT does not track XLA executable versions\."
    ),
)
# The start of an absl/XLA log line ("E1216 ..."), or a prefix of one: held back until its newline.
_ABSL_START = re.compile(rb"^[EWIF](\d{4}|\d{0,3}$)")
_installed = {"warp": False, "stderr": False}


class QuietImport(importlib.abc.MetaPathFinder):
    """Wraps the loading of module ``name`` so that its 'warp is absent' prints are dropped."""

    def __init__(self, name: str = WARP_MODULE):
        self.name = name

    def find_spec(self, name, path=None, target=None):
        if name != self.name:
            return None
        sys.meta_path.remove(self)
        try:
            spec = importlib.util.find_spec(name)
        finally:
            sys.meta_path.insert(0, self)
        if spec is None or spec.loader is None:
            return spec
        exec_module = spec.loader.exec_module

        def quiet_exec(module):
            buf = io.StringIO()
            try:
                with contextlib.redirect_stdout(buf):
                    exec_module(module)
            finally:
                kept = [line for line in buf.getvalue().splitlines() if not _WARP_ABSENT.match(line)]
                if kept:
                    print("\n".join(kept))

        spec.loader.exec_module = quiet_exec
        return spec


def filter_fd2() -> None:
    """Route file descriptor 2 through a thread that drops the XLA false alarms, line by line."""
    read_fd, write_fd = os.pipe()
    real = os.dup(2)
    os.dup2(write_fd, 2)
    os.close(write_fd)

    def pump():
        with os.fdopen(read_fd, "rb", buffering=0) as src:
            pending = b""
            while chunk := src.read(65536):
                pending += chunk
                *lines, pending = pending.split(b"\n")
                out = b"".join(line + b"\n" for line in lines if not any(p.search(line) for p in _XLA_FALSE_ALARMS))
                if pending and not _ABSL_START.match(pending):  # e.g. a progress bar's \r update: show it now
                    out, pending = out + pending, b""
                if out:
                    os.write(real, out)
            if pending:
                os.write(real, pending)

    thread = threading.Thread(target=pump, name="stderr-filter", daemon=True)
    thread.start()

    def restore():
        """At exit: put the real stderr back (closing the pipe) and let the pump drain it."""
        with contextlib.suppress(Exception):
            sys.stderr.flush()
        os.dup2(real, 2)
        thread.join(timeout=5)

    atexit.register(restore)


def quiet_third_party(filter_native_stderr: bool = False) -> None:
    """Install the warp-import filter (idempotent); with ``filter_native_stderr``, also filter fd 2."""
    if not _installed["warp"] and WARP_MODULE not in sys.modules:
        sys.meta_path.insert(0, QuietImport())
        _installed["warp"] = True
    if filter_native_stderr and not _installed["stderr"]:
        sys.stderr.flush()
        filter_fd2()
        _installed["stderr"] = True
