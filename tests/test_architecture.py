"""The package's shape: no import circle between modules or folders, no file over 600 lines,
no function over 100 lines, no private name used outside its folder, the layers one way.

A *folder* is a subpackage of ``exo_ilc`` (``sim``, ``session``, ...) or a module at its root
(``checks``, ``arm``, ...); imports inside functions count as much as those at the top.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import exo_ilc

PACKAGE = Path(exo_ilc.__file__).parent
MAX_LINES = 600
#: Modules still over the limit, being split along their seams (this set only shrinks).
OVER_LIMIT: set[str] = set()


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """The package modules ``name`` imports, at any depth of its code (local imports too)."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                root = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*root, base] if base else root)
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for target in targets:
            # the deepest package module the import names
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target and target != name and target.startswith("exo_ilc"):
                found.add(target)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _cycle() -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(GRAPH[node]):
            # a package's __init__ re-exporting its own modules is not a circle of logic
            if node == "exo_ilc" or nxt == "exo_ilc":
                continue
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if state.get(nxt) is None:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(GRAPH):
        if state.get(node) is None:
            found = visit(node)
            if found:
                return found
    return None


def test_the_import_graph_has_no_circle():
    cycle = _cycle()
    assert cycle is None, " -> ".join(cycle)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_module_is_over_600_lines(name):
    lines = MODULES[name].read_text().count("\n")
    if name in OVER_LIMIT:
        assert lines > MAX_LINES, f"{name} is within the limit now: remove it from OVER_LIMIT"
        pytest.xfail(f"{lines} lines, to be split")
    assert lines <= MAX_LINES, f"{MODULES[name]}: {lines} lines"


def test_the_control_layer_never_imports_pinocchio_or_the_simulation():
    for name, path in MODULES.items():
        if not name.startswith("exo_ilc.control"):
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
                names.append(getattr(node, "module", None) or "")
                for mod in names:
                    assert not mod.startswith(("pinocchio", "exo_ilc.sim", "exo_ilc.dynamics")), (
                        f"{name} imports {mod}"
                    )


def test_no_private_name_is_imported_from_another_module():
    crossing = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("exo_ilc"):
                crossing += [
                    f"{name} imports {node.module}.{a.name}"
                    for a in node.names
                    if a.name.startswith("_") and not a.name.startswith("__")
                ]
    assert not crossing, crossing


# ---------------------------------------------------------------------------- folders
def _folder(name: str) -> str:
    """``exo_ilc.sim.setup`` -> ``sim``; a module at the root is a folder of its own."""
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _folder_edges() -> dict[tuple[str, str], list[str]]:
    """(importing folder, imported folder) -> the module imports that make the edge."""
    edges: dict[tuple[str, str], list[str]] = {}
    for name, targets in GRAPH.items():
        for target in targets:
            if "exo_ilc" in (name, target):  # the curated API re-exports: not an edge
                continue
            a, b = _folder(name), _folder(target)
            if a != b:
                edges.setdefault((a, b), []).append(f"{name} -> {target}")
    return edges


FOLDER_EDGES = _folder_edges()


def _folder_cycle() -> list[str] | None:
    graph: dict[str, set[str]] = {}
    for a, b in FOLDER_EDGES:
        graph.setdefault(a, set()).add(b)
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if state.get(nxt) is None and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if state.get(node) is None and (found := visit(node)):
            return found
    return None


def test_no_two_folders_import_each_other():
    cycle = _folder_cycle()
    if cycle:
        why = [FOLDER_EDGES[a, b][0] for a, b in zip(cycle, cycle[1:], strict=False)]
        pytest.fail(f"{' -> '.join(cycle)}: {'; '.join(why)}", pytrace=False)


# ---------------------------------------------------------------------------- private names
def _private_definitions(tree: ast.AST) -> set[str]:
    """The private names a module defines: functions, classes, attributes of ``self``."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            found.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            found.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            found.add(node.id)
    return {n for n in found if n.startswith("_") and not n.startswith("__")}


TREES = {name: ast.parse(path.read_text(), str(path)) for name, path in MODULES.items()}
#: Private names still read outside their folder ("module uses name"): this set only shrinks.
PRIVATE_CROSSINGS: set[str] = set()


def test_no_private_name_is_used_outside_its_folder():
    """``obj._name`` where ``_name`` is defined only in another folder: reaching inside."""
    defined: dict[str, set[str]] = {}
    for name, tree in TREES.items():
        defined.setdefault(_folder(name), set()).update(_private_definitions(tree))
    crossing = []
    for name, tree in TREES.items():
        own = defined[_folder(name)]
        for node in ast.walk(tree):
            if not isinstance(node, ast.Attribute) or not node.attr.startswith("_"):
                continue
            if node.attr.startswith("__") or node.attr in own:
                continue
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                continue
            homes = sorted(f for f, names in defined.items() if node.attr in names)
            if homes and f"{name} uses {node.attr}" not in PRIVATE_CROSSINGS:
                crossing.append(f"{name}:{node.lineno} uses {node.attr} of {', '.join(homes)}")
    assert not crossing, crossing


# ---------------------------------------------------------------------------- function length
MAX_FUNCTION_LINES = 100
#: Functions still over the limit (their length now), being split along their seams: this
#: list only shrinks, and a function that got shorter must have its number lowered.
LONG_FUNCTIONS: dict[str, int] = {}


def _function_lengths() -> dict[str, int]:
    """``module:Class.function`` -> its lines, from ``def`` to its last line."""
    out = {}

    def walk(node, module, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                qualified = f"{prefix}{child.name}"
                out[f"{module}:{qualified}"] = child.end_lineno - child.lineno + 1
                walk(child, module, qualified + ".")
            elif isinstance(child, ast.ClassDef):
                walk(child, module, f"{prefix}{child.name}.")

    for name, tree in TREES.items():
        walk(tree, name, "")
    return out


def test_no_function_is_over_100_lines():
    lengths = _function_lengths()
    over = {f: n for f, n in lengths.items() if n > MAX_FUNCTION_LINES}
    new = {f: n for f, n in over.items() if f not in LONG_FUNCTIONS}
    assert not new, f"over {MAX_FUNCTION_LINES} lines: {new}"
    grown = {f: (LONG_FUNCTIONS[f], n) for f, n in over.items() if n > LONG_FUNCTIONS[f]}
    assert not grown, f"longer than allowed (allowed, now): {grown}"
    stale = sorted(f for f in LONG_FUNCTIONS if over.get(f) != LONG_FUNCTIONS[f])
    assert not stale, f"shorter now (lower its number, or remove it when within the limit): {stale}"


# ---------------------------------------------------------------------------- the tests
TESTS = PACKAGE.parents[1] / "tests"


def test_no_test_module_imports_another():
    """What tests share lives in tests/support (and conftest.py), not in a test module."""
    crossing = []
    for path in sorted(TESTS.glob("test_*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                module = node.module or ""
                names = [module, *(f"{module}.{a.name}" for a in node.names)]
                if node.level:
                    names = [f"tests.{n}" if n else "tests" for n in names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            bad = [n for n in names if n.startswith(("tests.test_", "tests.conftest"))]
            bad += [n for n in names if n == "tests" and node.level == 0]
            if bad:
                crossing.append(f"{path.name}:{node.lineno} imports {bad[0]}")
    assert not crossing, crossing
