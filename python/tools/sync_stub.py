"""Copy the compiled extension's docstrings into python/incusreg/_incusreg.pyi.

The docstrings are written once, in the Rust doc comments of python/src; the stub adds the types
the extension cannot state. Run after changing a doc comment (tests/test_python_stub.py fails until
then):  .venv/bin/python python/tools/sync_stub.py
A stub entry without a docstring gets one; signatures are not rewritten (the test names a mismatch).
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

from incusreg import _incusreg as ext

STUB = Path(__file__).resolve().parents[1] / "incusreg" / "_incusreg.pyi"


def docstring_lines(doc: str, indent: str) -> list[str]:
    body = inspect.cleandoc(doc).splitlines()
    if len(body) == 1:
        return [f'{indent}"""{body[0]}"""']
    return [f'{indent}"""{body[0]}'] + [f"{indent}{line}" if line else "" for line in body[1:-1]] + [
        f'{indent}{body[-1]}"""'
    ]


def edits(tree: ast.Module, lines: list[str]) -> list[tuple[int, int, list[str]]]:
    """(first line, end line, replacement) for every stub entry whose docstring differs."""
    out = []

    def visit(nodes, owner):
        for node in nodes:
            if not isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                continue
            name = "__init__" if node.name == "__init__" else node.name
            obj = getattr(owner, name, None)
            if obj is None or name == "__init__":
                continue
            doc = obj.__doc__ if not isinstance(obj, property) else obj.__doc__
            if isinstance(node, ast.ClassDef):
                visit(node.body, obj)
            if not doc:
                continue
            indent = " " * (node.col_offset + 4)
            first = node.body[0]
            literal = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
            has_doc = literal and isinstance(first.value.value, str)
            new = docstring_lines(doc, indent)
            if has_doc:
                if inspect.cleandoc(first.value.value) != inspect.cleandoc(doc):
                    out.append((first.lineno, first.end_lineno, new))
            elif literal and first.value.value is Ellipsis:
                line = lines[first.lineno - 1]
                if first.lineno == node.lineno or line.rstrip().endswith(": ..."):
                    head = line.rstrip()[: -len("...")].rstrip()
                    out.append((first.lineno, first.lineno, [head] + new + [f"{indent}..."]))
                else:
                    out.append((first.lineno, first.lineno, new + [line]))

    visit(tree.body, ext)
    return out


def main() -> None:
    text = STUB.read_text()
    lines = text.splitlines()
    changes = sorted(edits(ast.parse(text), lines), reverse=True)
    for first, end, new in changes:
        lines[first - 1 : end] = new
    STUB.write_text("\n".join(lines) + "\n")
    print(f"{STUB}: {len(changes)} docstring(s) updated")


if __name__ == "__main__":
    main()
