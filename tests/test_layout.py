"""The package's seams: no private name crosses a module, no import circle, no import against the
layering, no module over 800 lines, every module says its job in its docstring."""
from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "clfstudy"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("shortrepr", "interrupts", "sim", "run"),        # the reprs' length rule, Ctrl-C at safe points; the two packages' docstrings
    ("version", "trajectory", "leaves"),              # vocabulary: no import of ours but the reprs' rule
    ("sim._numba_cache", "sim.aircraft"),             # physics: clfstudy/sim/
    ("sim.wind",), ("sim.model",), ("sim.control",), ("sim.dop853", "sim.dp5", "sim.columns"), ("sim.engine",),
    ("sim.rhs", "sim.canonical", "sim.reference", "sim.zerodyn"), ("sim.linear",), ("sim.margins",),
    ("adequacy",), ("runsummary",), ("probability",),  # metrics
    ("inputs",), ("study",), ("studyschema",),        # the study: YAML -> cases
    ("store",),                                       # the results directory: nothing of sim/ or run/
    ("run.pipeline",), ("run.recompute",), ("run.executors", "run.budget", "run.batches"), ("run.preload",),
    ("run.refine", "run.sensitivity", "run.search"), ("run.runner",),  # running: clfstudy/run/
    ("report",), ("casework",), ("notebook", "diff"), ("docgen",), ("cli",), ("__main__",),  # output
    ("__init__",),                                    # the package's entry points
)
"""The layer order, first to last: a module imports only modules of earlier layers (a
package's modules among themselves are held to the cycle check only).  ``__init__`` is the
package itself, whose entry-point functions import the module they call."""
MAX_LINES = 800
SPLIT_PACKAGES = ("sim", "run")
"""Packages whose modules are layered one by one (the others' modules are one unit)."""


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


# ---------------------------------------------------------------- the import graph
def _modules(root: Path) -> dict[str, Path]:
    """Dotted module name (``pkg.study.axes``; a package by its own name) -> file, under ``root``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the modules of the package under ``root`` it imports anywhere in its file
    (module level, inside functions, under ``TYPE_CHECKING``)."""
    modules = _modules(root)
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                for alias in node.names:  # ``from . import study``: the module itself
                    sub = f"{module}.{alias.name}"
                    targets.add(sub if sub in modules else module)
            elif isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
        graph[name] = {t for t in targets if t in modules and t != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _unit(module: str) -> str:
    """The layer unit of a module: its first part below the package (``__init__`` for the package)."""
    parts = module.split(".")
    if len(parts) > 2 and parts[1] in SPLIT_PACKAGES:
        return f"{parts[1]}.{parts[2]}"
    return parts[1] if len(parts) > 1 else "__init__"


def against_the_layering(graph: dict[str, set[str]], layers=LAYERS) -> list[str]:
    """Every import of a module of the same or a later layer; a unit missing from ``layers``."""
    rank = {unit: i for i, layer in enumerate(layers) for unit in layer}
    out = []
    for module in sorted(graph):
        if _unit(module) not in rank:
            out.append(f"{module}: not in LAYERS; add it to its layer")
            continue
        for target in sorted(graph[module]):
            a, b = _unit(module), _unit(target)
            if a != b and rank.get(b, len(layers)) >= rank[a]:
                out.append(f"{module} imports {target}")
    return out


def _docstring_problem(path: Path) -> str | None:
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))
    if not doc:
        return "no docstring"
    summary = " ".join(doc.split("\n\n")[0].split())
    if not summary.endswith(".") or ". " in summary.replace("e.g. ", "").replace("i.e. ", ""):
        return f"the summary is not one sentence: {summary[:80]!r}"
    return None


# ---------------------------------------------------------------- the package
def test_no_private_name_crosses_a_module_boundary():
    uses = [use for path in sorted(PACKAGE.rglob("*.py")) for use in _cross_module_private_uses(path)]
    assert uses == []


def test_no_import_circle():
    assert cycles(import_graph(PACKAGE)) == []


def test_no_import_against_the_layering():
    assert against_the_layering(import_graph(PACKAGE)) == []


def test_no_module_over_800_lines():
    long = {str(p.relative_to(PACKAGE)): n for p in sorted(PACKAGE.rglob("*.py"))
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert long == {}


def test_every_module_says_its_job_in_one_sentence():
    problems = {str(p.relative_to(PACKAGE)): why for p in sorted(PACKAGE.rglob("*.py"))
                if (why := _docstring_problem(p))}
    assert problems == {}


# ---------------------------------------------------------------- the checks can fail
def test_the_counter_sees_a_private_import(tmp_path):
    """The check can fail: it finds both forms in a file that has them."""
    probe = tmp_path / "probe.py"
    probe.write_text("from .study import _hidden\nfrom clfstudy import store\nx = store._secret\n")
    assert _cross_module_private_uses(probe) == ["probe.py: from .study import _hidden",
                                                 "probe.py: store._secret"]


def _probe_package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "pkg"
    for name, text in {"__init__.py": '"""A probe."""\n', **files}.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def test_the_graph_sees_a_circle_held_by_a_function_level_import(tmp_path):
    root = _probe_package(tmp_path, {
        "a.py": "from .b import f\n",
        "b.py": "def f():\n    from . import a\n",
        "sub/__init__.py": "from .x import g\n",
        "sub/x.py": "from pkg.sub import y\n",  # absolute, into the package's own module
        "sub/y.py": "from .. import c\n",
        "c.py": "import pkg.sub.x\n",
    })
    assert cycles(import_graph(root)) == [["pkg.a", "pkg.b"], ["pkg.c", "pkg.sub.x", "pkg.sub.y"]]


def test_the_layering_sees_an_upward_import(tmp_path):
    root = _probe_package(tmp_path, {
        "low.py": "def f():\n    from .high import g\n",
        "high.py": "from .low import f\n",
        "stray.py": "",
    })
    found = against_the_layering(import_graph(root), layers=(("low",), ("high",), ("__init__",)))
    assert found == ["pkg.low imports pkg.high", "pkg.stray: not in LAYERS; add it to its layer"]


def test_the_docstring_check_sees_a_list_of_jobs(tmp_path):
    none, two = tmp_path / "none.py", tmp_path / "two.py"
    none.write_text("x = 1\n")
    two.write_text('"""Reads the file. Writes the report."""\n')
    assert _docstring_problem(none) == "no docstring"
    assert _docstring_problem(two).startswith("the summary is not one sentence")
