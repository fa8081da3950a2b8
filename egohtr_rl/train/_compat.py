"""brax 0.14.2 (the latest release) still calls ``jax.device_put_replicated``, which JAX 0.10 removed
from its public namespace; the implementation remains in ``jax._src.api``. Re-expose it once."""

from __future__ import annotations

import jax


def install() -> None:
    try:
        jax.device_put_replicated  # noqa: B018
    except AttributeError:
        from jax._src import api

        jax.device_put_replicated = api.device_put_replicated
