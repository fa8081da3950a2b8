"""Where egohtr-rl keeps its caches: ``$EGOHTR_RL_CACHE``, else ``$XDG_CACHE_HOME/egohtr-rl``, else
``~/.cache/egohtr-rl`` (convex hulls of scenes, compiled JAX programs)."""

from __future__ import annotations

import os
from pathlib import Path


def cache_base() -> Path:
    base = os.environ.get("EGOHTR_RL_CACHE") or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "egohtr-rl"
    return Path(base)


def enable_jax_compilation_cache() -> None:
    """Keep compiled JAX programs across processes (an MJX step compiles for ~30 s on CPU).

    Sets JAX's own environment variables, so call it before JAX is imported; a value the user set wins.
    """
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(cache_base() / "jax"))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
