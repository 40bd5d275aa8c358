"""The layout: data flows one way through the subpackages (parameters -> physics -> closed loop
-> studies -> faces), matplotlib only in `plotting`, private modules behind a public front,
and no module or function too long to read. Checked on the source."""

import ast
from pathlib import Path

import pytest


PKG = Path(__file__).parent.parent / "jaxtruck"

BASE = {"_core", "_errors", "_host", "_types", "_versions", "_compat"}  # every layer may use
# part -> parts it may import (an arrow means "is used by")
ALLOWED = {
    "_core": set(), "_errors": set(), "_host": set(), "_types": set(), "_versions": set(),
    "model": BASE,
    "sim": BASE | {"model"},
    "io": BASE | {"model", "sim"},
    "uncertainty": BASE | {"model", "sim", "io"},
    "safety": BASE | {"model", "sim", "io", "uncertainty"},
    "estimation": BASE | {"model", "sim", "io", "uncertainty"},
    "plotting": BASE | {"model", "io"},
    "env": BASE | {"model", "sim", "io", "uncertainty", "safety", "plotting"},
    "paper": BASE | {"model", "sim", "io", "uncertainty", "safety", "estimation", "plotting"},
    "cli": BASE | {"model", "sim", "io", "uncertainty", "safety", "estimation", "plotting",
                   "paper", "env"},
}
FRONT = {"__init__", "_compat"}  # the package's front and the 0.9 import paths
PHYSICS_KERNELS = {"_evaluate", "mass_and_forcing_ad"}  # one evaluation of the model each
MAX_MODULE_LINES, MAX_FUNCTION_LINES, MAX_COMMAND_LINES = 400, 60, 110  # lines


def _part(path: Path) -> str:
    rel = path.relative_to(PKG)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _modules():
    return sorted(PKG.rglob("*.py"))


def _imports(path: Path):
    """(parts of jaxtruck it imports, modules of its own subpackage it imports, external
    top-level packages, absolute imports of jaxtruck)."""
    parts, siblings, external, absolute = set(), set(), set(), False
    depth = len(path.relative_to(PKG).parts) - 1  # 0 for top-level modules
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            up = node.level - 1  # 0: this folder
            names = ([node.module] if node.module else [a.name for a in node.names])
            for name in names:
                first = name.split(".")[0]
                if up == 0 and depth == 1:
                    siblings.add(first)
                elif up == depth:  # from the package root
                    parts.add(first)
        elif isinstance(node, ast.ImportFrom) and node.module:
            external.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            external |= {a.name.split(".")[0] for a in node.names}
    absolute = "jaxtruck" in external
    return parts, siblings, external - {"jaxtruck"}, absolute


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PKG)))
def test_imports_follow_the_data_flow(path):
    part = _part(path)
    parts, _, external, absolute = _imports(path)
    assert not absolute, "inside the package, import relatively"
    if part in FRONT:
        return
    assert part in ALLOWED, f"{part} has no place in the layout"
    assert parts - {part} <= ALLOWED[part], parts - {part} - ALLOWED[part]
    if part != "plotting":
        assert "matplotlib" not in external


def test_no_cycle_between_the_modules_of_a_subpackage():
    graph = {}
    for path in _modules():
        if len(path.relative_to(PKG).parts) == 2:
            _, siblings, _, _ = _imports(path)
            graph[(path.parent.name, path.stem)] = {(path.parent.name, s) for s in siblings
                                                    if s != "__init__"}
    state = {}

    def visit(node, trail):
        if state.get(node) == "done":
            return
        assert state.get(node) != "open", f"import cycle: {trail + [node]}"
        state[node] = "open"
        for nxt in graph.get(node, ()):
            if nxt[1] != "__init__" and node[1] != "__init__":
                visit(nxt, trail + [node])
        state[node] = "done"

    for node in graph:
        visit(node, [])


def test_subpackages_keep_their_modules_private_behind_a_front():
    for path in _modules():
        rel = path.relative_to(PKG)
        if len(rel.parts) == 2 and path.stem not in ("__init__", "__main__"):
            assert path.stem.startswith("_"), f"{rel}: a subpackage's modules are private"
    for front in PKG.glob("*/__init__.py"):
        for node in ast.parse(front.read_text()).body:
            if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
                for a in node.names:  # `X as X`: an explicit re-export (pyright, mkdocstrings)
                    assert a.asname == a.name, f"{front.parent.name}: {a.name} without `as`"


def test_no_module_or_function_is_too_long():
    for path in _modules():
        text = path.read_text()
        assert len(text.splitlines()) <= MAX_MODULE_LINES, path
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef) and node.name not in PHYSICS_KERNELS:
                body = node.body[1:] if ast.get_docstring(node) else node.body
                lines = node.end_lineno - body[0].lineno + 1 if body else 0
                assert lines <= MAX_FUNCTION_LINES, f"{path.name}: {node.name} has {lines} lines"
    for path in (PKG / "cli").glob("_*.py"):
        if path.stem != "_common":
            assert len(path.read_text().splitlines()) <= MAX_COMMAND_LINES, path
