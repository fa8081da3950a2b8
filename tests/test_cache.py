"""Cache locations: one base for scene hulls and compiled JAX programs, which JAX itself picks up."""

from __future__ import annotations

import os
import subprocess
import sys


def test_cli_points_jax_at_the_shared_cache(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")} | {"EGOHTR_RL_CACHE": str(tmp_path)}
    code = (
        "from egohtr_rl.cache import enable_jax_compilation_cache; enable_jax_compilation_cache()\n"
        "import jax; from egohtr_rl.scene.build import cache_root\n"
        "print(jax.config.jax_compilation_cache_dir); print(cache_root())"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout.split()
    assert out == [str(tmp_path / "jax"), str(tmp_path / "scenes")]
    # a directory the user chose wins
    env["JAX_COMPILATION_CACHE_DIR"] = str(tmp_path / "mine")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == str(tmp_path / "mine")
