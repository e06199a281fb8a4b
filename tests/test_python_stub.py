"""The type stubs of the compiled extension (python/incusreg/_incusreg.pyi) agree with it.

The stubs add the types the extension cannot state; everything else comes from the extension and
is checked here: the same public names, the same parameters of every function, method and
constructor (names, order, kinds, defaults), the same properties, and the same docstrings (written
once, in the Rust doc comments of python/src, and copied into the stubs).
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

import incusreg
from incusreg import _incusreg as ext

STUB = Path(incusreg.__file__).with_name("_incusreg.pyi")


def stub_tree() -> ast.Module:
    return ast.parse(STUB.read_text())


def public_names(obj) -> set[str]:
    return {n for n in vars(obj) if not n.startswith("_")}


def doc_of(node) -> str | None:
    d = ast.get_docstring(node)
    return inspect.cleandoc(d) if d else None


def runtime_doc(obj) -> str | None:
    d = obj.__doc__
    return inspect.cleandoc(d) if d else None


def stub_params(fn: ast.FunctionDef, drop_self: bool) -> list[tuple[str, str, object]]:
    """(name, kind, default) of a stub function's parameters, as inspect names them."""
    a = fn.args
    positional = [(p, "POSITIONAL_ONLY") for p in a.posonlyargs] + [(p, "POSITIONAL_OR_KEYWORD") for p in a.args]
    defaults = [inspect.Parameter.empty] * (len(positional) - len(a.defaults)) + [ast.literal_eval(d) for d in a.defaults]
    out = [(p.arg, kind, d) for (p, kind), d in zip(positional, defaults)]
    if a.vararg:
        out.append((a.vararg.arg, "VAR_POSITIONAL", inspect.Parameter.empty))
    for p, d in zip(a.kwonlyargs, a.kw_defaults):
        out.append((p.arg, "KEYWORD_ONLY", inspect.Parameter.empty if d is None else ast.literal_eval(d)))
    if a.kwarg:
        out.append((a.kwarg.arg, "VAR_KEYWORD", inspect.Parameter.empty))
    return out[1:] if drop_self else out


def runtime_params(obj, drop_self: bool) -> list[tuple[str, str, object]]:
    params = list(inspect.signature(obj).parameters.values())
    out = [(p.name, p.kind.name, p.default) for p in params]
    if drop_self:
        out = out[1:]
        # The extension's methods take self positionally only; the stubs' plain `self` is the same.
    return out


def same_params(stub, runtime) -> bool:
    """Kinds compare loosely where the extension is stricter than a stub can say without `/`."""
    if [(n, d) for n, _, d in stub] != [(n, d) for n, _, d in runtime]:
        return False
    loose = {"POSITIONAL_ONLY": "POSITIONAL_OR_KEYWORD"}
    return all(loose.get(a, a) == loose.get(b, b) for (_, a, _), (_, b, _) in zip(stub, runtime))


def stub_items():
    """Top-level functions, classes and variables of the stub, by name."""
    items = {}
    for node in stub_tree().body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            items[node.name] = node
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            items[node.target.id] = node
    return items


def test_the_stub_and_the_extension_have_the_same_names():
    runtime = public_names(ext) | {"__version__"}
    assert set(stub_items()) == runtime


@pytest.mark.parametrize("name", sorted(n for n, node in stub_items().items() if isinstance(node, ast.FunctionDef)))
def test_functions_agree(name):
    node, fn = stub_items()[name], getattr(ext, name)
    stub, runtime = stub_params(node, False), runtime_params(fn, False)
    assert same_params(stub, runtime), f"{name}: stub {stub} vs extension {runtime}"
    assert doc_of(node) == runtime_doc(fn), f"{name}: the docstrings differ"


@pytest.mark.parametrize("name", sorted(n for n, node in stub_items().items() if isinstance(node, ast.ClassDef)))
def test_classes_agree(name):
    node, cls = stub_items()[name], getattr(ext, name)
    assert doc_of(node) == runtime_doc(cls), f"{name}: the class docstrings differ"
    members = {m.name: m for m in node.body if isinstance(m, ast.FunctionDef)}
    init = members.pop("__init__")
    stub, runtime = stub_params(init, True), runtime_params(cls, False)
    assert same_params(stub, runtime), f"{name}(): stub {stub} vs extension {runtime}"
    properties = {n for n, m in members.items() if any(isinstance(d, ast.Name) and d.id == "property" for d in m.decorator_list)}
    runtime_properties = {n for n, v in vars(cls).items() if not n.startswith("_") and inspect.isdatadescriptor(v)}
    assert properties == runtime_properties, name
    assert set(members) == public_names(cls), name
    for m, fn_node in members.items():
        attr = vars(cls)[m]
        assert doc_of(fn_node) == runtime_doc(attr), f"{name}.{m}: the docstrings differ"
        if m not in properties:
            stub, runtime = stub_params(fn_node, True), runtime_params(getattr(cls, m), True)
            assert same_params(stub, runtime), f"{name}.{m}: stub {stub} vs extension {runtime}"
