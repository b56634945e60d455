"""The package's seams: no module reaches into another's private names."""
from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "clfstudy"


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _cross_module_private_uses(path: Path) -> list[str]:
    """``from .x import _y`` and ``x._y`` (x a clfstudy module imported here) in one file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found, modules = [], set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            ours = node.level > 0 or (node.module or "").split(".")[0] == "clfstudy"
            if not ours:
                continue
            for alias in node.names:
                if _private(alias.name):
                    found.append(f"{path.name}: from {'.' * node.level}{node.module or ''} import {alias.name}")
                else:
                    modules.add(alias.asname or alias.name)  # may be a module (from . import study)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "clfstudy":
                    modules.add(alias.asname or alias.name.split(".")[0])
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                and node.value.id in modules and _private(node.attr):
            found.append(f"{path.name}: {node.value.id}.{node.attr}")
    return found


def test_no_private_name_crosses_a_module_boundary():
    uses = [use for path in sorted(PACKAGE.rglob("*.py")) for use in _cross_module_private_uses(path)]
    assert uses == []


def test_the_counter_sees_a_private_import(tmp_path):
    """The check can fail: it finds both forms in a file that has them."""
    probe = tmp_path / "probe.py"
    probe.write_text("from .study import _hidden\nfrom clfstudy import store\nx = store._secret\n")
    assert _cross_module_private_uses(probe) == ["probe.py: from .study import _hidden",
                                                 "probe.py: store._secret"]
