"""The one-way data flow of architecture.md, checked on the source."""

import ast
from pathlib import Path

import pytest


PKG = Path(__file__).parent.parent / "jaxtruck"

# module -> sibling modules it may import (architecture.md: an arrow means "is used by")
ALLOWED = {
    "params": set(),
    "state": {"params"},
    "kinematics": set(),
    "tyres": set(),
    "forces": set(),
    "model": {"params", "state", "kinematics", "tyres", "forces"},
    "paths": set(),
    "controllers": {"state", "paths"},
    "scenarios": {"controllers", "state", "paths"},
    "simulate": {"model", "params", "scenarios", "state", "controllers", "paths", "kinematics",
                 "solvers"},
    "sensitivity": {"controllers", "model", "params", "scenarios", "simulate", "state"},
    "distributions": {"params"},
    "ensemble": {"controllers", "distributions", "model", "params", "scenarios", "simulate"},
    "propagation": {"distributions", "ensemble", "paths", "simulate"},
    "warning": {"params", "simulate"},
    "adaptation": {"controllers", "distributions", "ensemble", "model", "params", "scenarios",
                   "simulate", "warning"},
    "io": {"params", "model", "state"},
    # estimation makes recordings (io's data format) of synthetic runs
    # and hands its estimate to the ensembles as a distribution
    "estimation": {"controllers", "distributions", "io", "model", "params", "scenarios",
                   "simulate", "state"},
    # a learned residual of the hybrid model: features of the state
    "residual": {"state", "tyres"},
    # the paper's studies, on the library's public pieces; its claims and report: no imports
    "paper": {"adaptation", "distributions", "ensemble", "estimation", "model", "params",
              "propagation", "scenarios", "sensitivity", "warning"},
    "report": set(),
    "plotting": set(),
    "solvers": set(),
    # settings of XLA's CPU backend (before JAX starts it)
    "host": set(),
}


def _imports(path: Path) -> tuple[set[str], set[str]]:
    siblings, external = set(), set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1:
                siblings |= {node.module} if node.module else {a.name for a in node.names}
            elif node.module:
                external.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            external |= {a.name.split(".")[0] for a in node.names}
    return siblings, external


@pytest.mark.parametrize("module", sorted(ALLOWED))
def test_imports_follow_the_data_flow(module):
    siblings, external = _imports(PKG / f"{module}.py")
    assert siblings <= ALLOWED[module], siblings - ALLOWED[module]
    assert "jaxtruck" not in external  # siblings are imported relatively
    if module != "plotting":
        assert "matplotlib" not in external


def test_every_module_is_covered():
    modules = {p.stem for p in PKG.glob("*.py")} - {"__init__", "cli"}
    assert modules == set(ALLOWED)
