"""Imports point down the layers of ``egohtr_rl/layers.py``, function-level imports included, and
every function-level import says why it is lazy."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

from egohtr_rl.layers import LAYERS, layer_of

PACKAGE = Path(__file__).resolve().parent.parent / "egohtr_rl"


def modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def resolve(name: str, known: dict) -> str | None:
    """The module an imported dotted name refers to (``from a.b import c``: a.b.c if a module, else a.b)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def import_edges() -> list[tuple[str, str, int, bool]]:
    """(importer, imported module, line, inside a function) for every egohtr_rl import."""
    known = modules()
    edges = []
    for mod, path in sorted(known.items()):
        tree = ast.parse(path.read_text())
        lazy_lines = {
            n.lineno
            for f in ast.walk(tree)
            if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
            for n in ast.walk(f)
            if isinstance(n, (ast.Import, ast.ImportFrom))
        }
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("egohtr_rl"):
                names = [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names if a.name.startswith("egohtr_rl")]
            else:
                continue
            for name in names:
                target = resolve(name, known)
                if target and target != mod:
                    edges.append((mod, target, node.lineno, node.lineno in lazy_lines))
    return edges


def package_graph(edges) -> str:
    """One line per top-level unit: what it imports (for the record)."""
    unit = lambda m: m.split(".")[1] if m.count(".") else m  # noqa: E731
    graph = defaultdict(set)
    for a, b, _, _ in edges:
        if unit(a) != unit(b):
            graph[unit(a)].add(unit(b))
    return "\n".join(f"{k} -> {', '.join(sorted(v))}" for k, v in sorted(graph.items()))


def test_every_module_has_a_layer():
    missing = []
    for mod in modules():
        try:
            layer_of(mod)
        except KeyError:
            missing.append(mod)
    assert not missing, f"add these to egohtr_rl/layers.py: {missing}"


def test_no_import_goes_up_a_layer():
    edges = import_edges()
    print(package_graph(edges))
    upward = [
        f"{a} ({LAYERS[layer_of(a)][0]}) imports {b} ({LAYERS[layer_of(b)][0]}) at line {line}"
        for a, b, line, _ in edges
        if layer_of(b) > layer_of(a)
    ]
    assert not upward, "\n".join(upward)


def test_the_layer_check_catches_an_upward_import():
    """The rule above can fail: the scene importing the retargeter would be reported."""
    assert layer_of("egohtr_rl.retarget.pipeline") > layer_of("egohtr_rl.scene.fitted")
    assert (
        layer_of("egohtr_rl.motion.contact_labels")
        < layer_of("egohtr_rl.scene.fitted")
        < layer_of("egohtr_rl.motion.reference")
    )
    assert layer_of("egohtr_rl.cli") == len(LAYERS) - 1 and layer_of("egohtr_rl") == 0


def unexplained_lazy_imports() -> list[str]:
    """Function-level imports without a ``# lazy: reason`` comment on their line, or above their
    block of imports (a ``try:`` line with the comment counts)."""
    out = []
    for mod, path in sorted(modules().items()):
        lines = path.read_text().splitlines()
        tree = ast.parse("\n".join(lines))
        for f in ast.walk(tree):
            if not isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            imports = [n for n in ast.walk(f) if isinstance(n, (ast.Import, ast.ImportFrom))]
            import_lines = {i for n in imports for i in range(n.lineno - 1, n.end_lineno)}
            for node in imports:
                i = node.lineno - 1
                explained = "# lazy:" in lines[i]
                while not explained and i > 0:
                    i -= 1
                    text = lines[i].strip()
                    if "# lazy:" in text:
                        explained = True
                    elif text and i not in import_lines and text != "try:":
                        break
                if not explained:
                    out.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}")
    return sorted(set(out))


def test_every_lazy_import_says_why():
    missing = unexplained_lazy_imports()
    assert not missing, "function-level imports without a '# lazy: reason' comment: " + ", ".join(missing)
