"""Cache locations: one base for scene hulls and compiled JAX programs, which JAX itself picks up."""

from __future__ import annotations

import os
import subprocess
import sys

from egohtr_rl.cache import cpu_key


def _clean_env(cache_base) -> dict[str, str]:
    """This process's environment without JAX's variables, the caches under ``cache_base``."""
    return {k: v for k, v in os.environ.items() if not k.startswith("JAX_")} | {"EGOHTR_RL_CACHE": str(cache_base)}


def _printed(code: str, env: dict[str, str]) -> list[str]:
    """What a fresh Python process running ``code`` prints, split into words."""
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return run.stdout.split()


def test_cli_points_jax_at_the_shared_cache(tmp_path):
    env = _clean_env(tmp_path)
    code = (
        "from egohtr_rl.cache import enable_jax_compilation_cache; enable_jax_compilation_cache()\n"
        "import jax; from egohtr_rl.scene.build import cache_root\n"
        "print(jax.config.jax_compilation_cache_dir); print(cache_root())"
    )
    jax_dir = tmp_path / "jax" / f"cpu-{cpu_key()}"  # keyed by the host CPU
    assert _printed(code, env) == [str(jax_dir), str(tmp_path / "scenes")]
    # a directory the user chose wins
    env["JAX_COMPILATION_CACHE_DIR"] = str(tmp_path / "mine")
    assert _printed(code, env)[0] == str(tmp_path / "mine")


def test_cache_is_enabled_when_jax_was_imported_first(tmp_path):
    """The benchmarks import JAX at module level and enable the cache in main(): JAX has read its
    environment by then, so the function must set JAX's config, and a compiled program must land there."""
    code = (
        "import jax, jax.numpy as jnp\n"
        "from egohtr_rl.cache import enable_jax_compilation_cache; enable_jax_compilation_cache()\n"
        "print(jax.config.jax_compilation_cache_dir); print(jax.config.jax_persistent_cache_min_compile_time_secs)\n"
        "jax.jit(lambda x: jnp.sin(x) * 3.0)(jnp.ones(7)).block_until_ready()"
    )
    jax_dir = tmp_path / "jax" / f"cpu-{cpu_key()}"
    assert _printed(code, _clean_env(tmp_path)) == [str(jax_dir), "0.0"]
    assert any(jax_dir.iterdir()), "the jitted program was not written to the cache"


def test_cache_of_one_cpu_is_never_read_on_another():
    info = "processor\t: {}\nvendor_id\t: GenuineIntel\nmodel name\t: Xeon\nflags\t\t: {}\n\n"
    one = info.format(0, "fpu sse2 avx2") + info.format(1, "fpu sse2 avx2")
    assert cpu_key(one) == cpu_key(info.format(0, "avx2 sse2 fpu"))  # flag order and core count do not matter
    assert cpu_key(one) != cpu_key(info.format(0, "fpu sse2 avx2 avx512f"))  # one more feature: another directory
    assert len(cpu_key()) == 12
