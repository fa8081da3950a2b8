"""Inside ``egohtr_rl.g1motion`` every import points down the order its ``__init__`` documents, so a
task's reference goes reference -> convert -> detect -> the readers and never back up."""

from __future__ import annotations

import egohtr_rl.g1motion
from tests.test_layers import import_edges, modules

# bottom to top; modules on one rung import none of each other
ORDER = (("robot_io", "peer_formats", "foot_contacts"), ("detect",), ("convert",), ("reference",))


def rung(module: str) -> int:
    name = module.removeprefix("egohtr_rl.g1motion.")
    return next(i for i, names in enumerate(ORDER) if name in names)


def test_every_module_is_in_the_order_and_the_docstring():
    package = {m for m in modules() if m.startswith("egohtr_rl.g1motion.")}
    assert package == {f"egohtr_rl.g1motion.{n}" for names in ORDER for n in names}
    for names in ORDER:
        for name in names:
            assert f"``{name}``" in egohtr_rl.g1motion.__doc__


def test_imports_inside_the_package_point_down():
    inside = [
        (a, b)
        for a, b, _, _ in import_edges()
        if a.startswith("egohtr_rl.g1motion.") and b.startswith("egohtr_rl.g1motion.")
    ]
    assert ("egohtr_rl.g1motion.reference", "egohtr_rl.g1motion.convert") in inside  # the check sees edges
    upward = [f"{a} imports {b}" for a, b in inside if rung(b) >= rung(a)]
    assert not upward, upward
