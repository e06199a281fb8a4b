"""The Python package's structure: every module imports, the module-level import graph of the package
is acyclic, no module hides a dependency on another in a function-local import, and ``import
incusreg`` stays cheap (no torch, no training code)."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

PACKAGE = REPO / "python" / "incusreg"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imported(node: ast.AST) -> list[str]:
    """The incusreg modules an import statement loads (a submodule also runs its packages' __init__)."""
    names = []
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        # `from incusreg.data import geometry` loads incusreg.data.geometry when that is a module
        names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
    out = []
    for n in names:
        parts = n.split(".")
        for k in range(1, len(parts) + 1):
            m = ".".join(parts[:k])
            if m in MODULES:
                out.append(m)
    return out


def graph() -> dict[str, set[str]]:
    """Module → the package modules its module-level statements import."""
    g = {}
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(), str(path))
        deps = set()
        for node in tree.body:  # module level only: imports inside functions are checked separately
            for sub in ast.walk(node) if isinstance(node, (ast.If, ast.Try)) else [node]:
                deps.update(imported(sub))
        deps.discard(name)
        g[name] = deps
    return g


def find_cycle(g: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(g.get(m, ())):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state and (c := visit(d)):
                return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(g):
        if m not in state and (c := visit(m)):
            return c
    return None


def test_the_package_import_graph_is_acyclic():
    g = graph()
    assert len(g) > 20 and "incusreg.training.train" in g
    assert find_cycle(g) is None, " → ".join(find_cycle(g))
    # the checker finds a cycle where there is one
    assert find_cycle({**g, "incusreg.data.crop": g["incusreg.data.crop"] | {"incusreg.synthesis.crops"}})


def test_no_module_imports_another_inside_a_function():
    """A function-local import of a package module would hide a cycle from the graph above."""
    hidden = []
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(), str(path))
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    hidden += [f"{name}.{fn.name} imports {m}" for m in imported(node)]
    assert not hidden, hidden


@pytest.mark.parametrize("name", sorted(MODULES))
def test_every_module_imports(name):
    pytest.importorskip("torch")
    importlib.import_module(name)


def test_import_incusreg_loads_no_training_code():
    code = ("import sys, incusreg; incusreg.load_mesh, incusreg.coordinate_map, incusreg.render, incusreg.solve_pnp, "
            "incusreg.Estimator; print(sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'onnx', "
            "'onnxruntime', 'cv2') or m.startswith('incusreg.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['incusreg._incusreg']", out
