"""Importing the library prints nothing: every ``egohtr_rl`` module, imported in a fresh interpreter that
cannot import warp-lang (as after ``pip install -e .``), leaves stdout and stderr empty; asking for the
Warp physics there still says how to install it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.conftest import REPO

# The fresh interpreter: warp and mujoco_warp made absent (whether or not they are installed), then each module.
NO_WARP = """
import importlib, importlib.abc, json, sys
class NoWarp(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("warp", "mujoco_warp"):
            raise ModuleNotFoundError(f"No module named {name.split('.')[0]!r}", name=name)
sys.meta_path.insert(0, NoWarp())
"""


# As a user's shell has it: no JAX compilation cache (the suite's conftest sets one; a program loaded from
# it makes XLA log a line, and envs/terms.py builds a constant with jnp at import)
USER_ENV = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE"))}


def library_modules() -> list[str]:
    """Every module of the package (``__main__`` modules run a program when imported: left out)."""
    files = sorted((REPO / "egohtr_rl").rglob("*.py"))
    names = [".".join(p.relative_to(REPO).with_suffix("").parts) for p in files if p.stem != "__main__"]
    return [n.removesuffix(".__init__") for n in names]


def fresh_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=REPO, env=USER_ENV, capture_output=True, text=True)


def test_every_module_imports_without_a_word():
    modules = library_modules()
    assert len(modules) > 100 and "egohtr_rl.envs.physics" in modules and "egohtr_rl.viewer.server" in modules
    code = NO_WARP + f"for name in {modules!r}:\n    importlib.import_module(name)\n"
    done = fresh_python(code)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout == "" and done.stderr == ""


def test_the_warp_physics_without_warp_says_how_to_install_it():
    code = NO_WARP + (
        "from egohtr_rl.envs.physics import PhysicsError, check_warp\n"
        "try:\n    check_warp()\nexcept PhysicsError as err:\n    print(json.dumps([err.field, err.message]))\n"
    )
    done = fresh_python(code)
    assert done.returncode == 0 and done.stderr == "", done.stderr[-3000:]
    field, message = json.loads(done.stdout)
    assert field == "env.physics" and "pip install" in message and "warp-lang" in message
