"""Imports point down the layers of ``egohtr_rl/layers.py``, function-level imports included; each
package lies in one layer; no two packages import each other; every function-level import says why
it is lazy."""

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


def unit(module: str) -> str:
    """The top-level package or module of ``egohtr_rl`` a module belongs to (``egohtr_rl.motion.bvh``: motion)."""
    return module.split(".")[1] if module.count(".") else module


def unit_edges(edges) -> dict[tuple[str, str], str]:
    """(importer unit, imported unit) -> the first import that makes it, as ``module:line``."""
    out = {}
    for a, b, line, _ in sorted(edges):
        if unit(a) != unit(b):
            out.setdefault((unit(a), unit(b)), f"{a}:{line}")
    return out


def package_graph(edges) -> str:
    """One line per top-level unit: what it imports (for the record)."""
    graph = defaultdict(set)
    for a, b in unit_edges(edges):
        graph[a].add(b)
    return "\n".join(f"{k} -> {', '.join(sorted(v))}" for k, v in sorted(graph.items()))


def packages(mods) -> list[str]:
    """Every package below the root: a dotted name that holds other modules."""
    return sorted({m.rpartition(".")[0] for m in mods} - {"", "egohtr_rl"})


def mixed_layer_packages(mods, layers=LAYERS) -> list[str]:
    """Packages whose modules sit in more than one of ``layers``, each with its modules per layer."""
    out = []
    for pkg in packages(mods):
        by_layer = defaultdict(list)
        for m in sorted(mods):
            if m == pkg or m.startswith(pkg + "."):
                by_layer[layers[layer_of(m, layers)][0]].append(m)
        if len(by_layer) > 1:
            out.append(f"{pkg}: " + "; ".join(f"{name}: {', '.join(ms)}" for name, ms in by_layer.items()))
    return out


def package_cycles(edges) -> list[str]:
    """Each set of top-level units that import each other, directly or round a longer cycle: its members
    and a shortest cycle through it, every step with the import that makes it."""
    where = unit_edges(edges)
    graph = defaultdict(set)
    for a, b in where:
        graph[a].add(b)

    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for nxt in graph[todo.pop()] - seen:
                seen.add(nxt)
                todo.append(nxt)
        return seen

    units = sorted({u for pair in where for u in pair})
    reaches = {u: reach(u) for u in units}
    out, done = [], set()
    for u in units:
        if u in done or u not in reaches[u]:
            continue
        group = {v for v in reaches[u] if u in reaches[v]}
        done |= group
        path, paths = None, {u: [u]}  # breadth first: a shortest cycle from u back to u inside the group
        todo = [u]
        while path is None:
            a = todo.pop(0)
            for b in sorted(graph[a] & group):
                if b == u:
                    path = paths[a] + [u]
                    break
                if b not in paths:
                    paths[b] = paths[a] + [b]
                    todo.append(b)
        steps = " -> ".join(f"{a} ({where[a, b]})" for a, b in zip(path, path[1:]))
        out.append(f"{', '.join(sorted(group))}: {steps} -> {u}")
    return out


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
        < layer_of("egohtr_rl.g1motion.reference")
    )
    assert layer_of("egohtr_rl.cli") == len(LAYERS) - 1 and layer_of("egohtr_rl") == 0


def test_each_package_lies_in_one_layer():
    mixed = mixed_layer_packages(list(modules()))
    assert not mixed, "packages split across layers (give each part a package of its own):\n" + "\n".join(mixed)


def test_no_two_packages_import_each_other():
    cycles = package_cycles(import_edges())
    assert not cycles, "packages that import each other:\n" + "\n".join(cycles)


# The layout before G1 motion files had a package of their own: motion split over two layers, and
# motion and scene importing each other.
SPLIT_LAYERS = (("motion types", ("motion",)), ("scene", ("scene",)), ("G1 motion files", ("motion.reference",)))
SPLIT_MODULES = ["egohtr_rl.motion", "egohtr_rl.motion.types", "egohtr_rl.motion.reference", "egohtr_rl.scene.mesh"]


def test_the_package_checks_catch_a_split_package_and_a_cycle():
    assert packages(SPLIT_MODULES) == ["egohtr_rl.motion", "egohtr_rl.scene"]
    assert mixed_layer_packages(SPLIT_MODULES, SPLIT_LAYERS) == [
        "egohtr_rl.motion: motion types: egohtr_rl.motion, egohtr_rl.motion.types; "
        "G1 motion files: egohtr_rl.motion.reference"
    ]
    two = [
        ("egohtr_rl.motion.reference", "egohtr_rl.scene.mesh", 17, False),
        ("egohtr_rl.scene.fitted", "egohtr_rl.motion.types", 18, False),
        ("egohtr_rl.scene.fitted", "egohtr_rl.scene.mesh", 5, False),  # inside one package: no cycle
    ]
    assert package_cycles(two) == [
        "motion, scene: motion (egohtr_rl.motion.reference:17) -> scene (egohtr_rl.scene.fitted:18) -> motion"
    ]
    three = [("egohtr_rl.a.x", "egohtr_rl.b", 1, False), ("egohtr_rl.b", "egohtr_rl.c.y", 2, True)]
    assert package_cycles(three) == []
    three.append(("egohtr_rl.c.z", "egohtr_rl.a", 3, False))
    assert package_cycles(three) == ["a, b, c: a (egohtr_rl.a.x:1) -> b (egohtr_rl.b:2) -> c (egohtr_rl.c.z:3) -> a"]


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
