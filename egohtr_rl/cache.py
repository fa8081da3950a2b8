"""Where egohtr-rl keeps its caches: ``$EGOHTR_RL_CACHE``, else ``$XDG_CACHE_HOME/egohtr-rl``, else
``~/.cache/egohtr-rl`` (convex hulls of scenes, compiled JAX programs)."""

from __future__ import annotations

import hashlib
import os
import platform
import sys
from pathlib import Path


def cache_base() -> Path:
    base = (
        os.environ.get("EGOHTR_RL_CACHE")
        or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "egohtr-rl"
    )
    return Path(base)


_CPU_FIELDS = ("vendor_id", "model name", "flags", "Features", "CPU implementer", "CPU part")


def _read_cpuinfo() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return f.read()
    except OSError:
        return ""


def cpu_key(cpuinfo: str | None = None) -> str:
    """12 hex digits identifying the host CPU: model and feature flags of the first processor in
    ``/proc/cpuinfo`` (Linux), plus the platform's machine and processor strings."""
    fields: dict[str, str] = {}
    for line in (_read_cpuinfo() if cpuinfo is None else cpuinfo).splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key in _CPU_FIELDS and key not in fields:
            fields[key] = " ".join(sorted(value.split()))
    info = f"{platform.machine()}|{platform.processor()}|{sorted(fields.items())}"
    return hashlib.sha256(info.encode()).hexdigest()[:12]


def jax_cache_dir() -> Path:
    """The persistent compilation cache of this host's CPU: ``<cache base>/jax/cpu-<key>``."""
    return cache_base() / "jax" / f"cpu-{cpu_key()}"


def enable_jax_compilation_cache() -> None:
    """Keep compiled JAX programs across processes (an MJX step compiles for ~30 s on CPU).

    The directory is keyed by the host CPU (``cpu_key``): XLA:CPU executables are built for the
    compiling machine's instruction set and may crash (SIGILL) on another. Sets JAX's own environment
    variables (a value the user set wins) and, where JAX is imported already (its config read the
    environment then), its config too: call it before the first compilation.
    """
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(jax_cache_dir()))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    jax = sys.modules.get("jax")
    if jax is not None:
        jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
        min_s = float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", min_s)
