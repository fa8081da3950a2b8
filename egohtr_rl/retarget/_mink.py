"""mink, imported without qpsolvers' JAX-backed solver probes (~1.7 s of start-up); daqp is used here."""

from __future__ import annotations

import sys


def _import_mink():
    blocked = [m for m in ("jax", "jaxopt") if m not in sys.modules]
    for m in blocked:
        sys.modules[m] = None  # `import jax` raises ImportError, which qpsolvers' probes skip
    try:  # lazy: with JAX hidden from qpsolvers' probes (see the module docstring)
        import mink
    finally:
        for m in blocked:
            del sys.modules[m]
    return mink


mink = _import_mink()
