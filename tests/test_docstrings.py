"""Every public definition of the package has a docstring.

Public: a module-level function or class whose name does not start with ``_``, and a method
(property included) of such a class whose name does not start with ``_``. Dunder methods,
``@overload`` stubs and property setters/deleters (the property's docstring covers them) are
not counted.
"""

from __future__ import annotations

import ast
from pathlib import Path

import bt_assembly

PACKAGE = Path(bt_assembly.__file__).parent

_Def = ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef


def _decorator_names(node: ast.FunctionDef | ast.AsyncFunctionDef) -> list[str]:
    names = []
    for d in node.decorator_list:
        target = d.func if isinstance(d, ast.Call) else d
        if isinstance(target, ast.Name):
            names.append(target.id)
        elif isinstance(target, ast.Attribute):
            names.append(target.attr)
    return names


def _exempt(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    return any(n in ("overload", "setter", "deleter") for n in _decorator_names(node))


def missing_docstrings(tree: ast.Module) -> list[tuple[int, str]]:
    """``(line, qualified name)`` of each public definition in ``tree`` without a docstring."""
    out: list[tuple[int, str]] = []
    for node in tree.body:
        if not isinstance(node, _Def) or node.name.startswith("_"):
            continue
        if not isinstance(node, ast.ClassDef) and _exempt(node):
            continue
        if ast.get_docstring(node) is None:
            out.append((node.lineno, node.name))
        if isinstance(node, ast.ClassDef):
            for member in node.body:
                if (isinstance(member, ast.FunctionDef | ast.AsyncFunctionDef)
                        and not member.name.startswith("_") and not _exempt(member)
                        and ast.get_docstring(member) is None):
                    out.append((member.lineno, f"{node.name}.{member.name}"))
    return out


def test_every_public_definition_has_a_docstring() -> None:
    missing = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        rel = path.relative_to(PACKAGE.parent)
        missing += [f"{rel}:{line}: {name}" for line, name in missing_docstrings(tree)]
    assert not missing, (f"{len(missing)} public definitions without a docstring:\n"
                         + "\n".join(missing))


def test_the_walk_finds_what_it_must() -> None:
    src = '''
def f(): pass
def _g(): pass
class C:
    """Doc."""
    def m(self): pass
    def _p(self): pass
    def __init__(self): pass
    @property
    def prop(self): pass
    @prop.setter
    def prop(self, v): pass
    @overload
    def o(self, x: int): ...
    def o(self, x):
        """Doc."""
class _Hidden:
    def m(self): pass
async def a(): pass
'''
    found = [name for _, name in missing_docstrings(ast.parse(src))]
    assert found == ["f", "C.m", "C.prop", "a"]
