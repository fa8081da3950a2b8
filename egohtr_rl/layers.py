"""The package's layers, bottom to top: a module imports only from its own layer or the ones below.

Each entry names modules and packages (a package covers its submodules); a module belongs to the
layer of its longest matching name. ``tests/test_layers.py`` walks every import, function-level
ones included, and fails on one that goes up a layer, on a package whose modules sit in different
layers, and on packages that import each other (directly or round a longer cycle).
"""

from __future__ import annotations

LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    (
        "foundation",
        (
            "egohtr_rl",
            "errors",
            "atomic",
            "schema",
            "readers",
            "cache",
            "quiet",
            "plots",
            "outputs",
            "layers",
            "project",
        ),
    ),
    (
        "human motion and the shared motion types",
        ("motion", "skeletons"),
    ),
    ("robot", ("robot",)),
    ("scene", ("scene",)),
    ("G1 motion files and tasks", ("g1motion", "tasks")),
    ("retarget, metrics and rendering", ("retarget", "metrics", "render")),
    ("envs", ("envs",)),
    ("train", ("train",)),
    ("export", ("export",)),
    ("viewer", ("viewer",)),
    ("queues", ("runner",)),
    ("ablations, suites and task building", ("ablate", "task_new", "suite")),
    ("cli", ("cli",)),
)


def layer_of(module: str, layers: tuple[tuple[str, tuple[str, ...]], ...] = LAYERS) -> int:
    """Index into ``layers`` of a module (``egohtr_rl.x.y``): its longest listed name or package."""
    name = module.removeprefix("egohtr_rl").removeprefix(".") or "egohtr_rl"
    best, best_len = None, -1
    for i, (_, names) in enumerate(layers):
        for n in names:
            if (name == n or name.startswith(n + ".")) and len(n) > best_len:
                best, best_len = i, len(n)
    if best is None:
        raise KeyError(f"{module} is in no layer of egohtr_rl/layers.py")
    return best
