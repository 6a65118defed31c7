"""The package's shape: no import circle, no file over 600 lines, the layers one way."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import exo_ilc

PACKAGE = Path(exo_ilc.__file__).parent
MAX_LINES = 600
#: Modules still over the limit, being split along their seams (this set only shrinks).
OVER_LIMIT = {"exo_ilc.urdf"}  # 664 lines after the load-time checks of limits and masses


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
