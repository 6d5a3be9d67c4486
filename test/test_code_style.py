"""Two house rules of docs/design.md, checked on the source: short functions, numpydoc on the pure API.

* No function over :data:`MAX_LINES` lines of code (its docstring not counted) unless its docstring says
  why, in a sentence that starts with ``Long on purpose:``.
* Every public function and public method of ``core/`` and ``bags/`` has a numpydoc docstring: a
  ``Parameters`` section when it takes arguments, ``Returns`` (or ``Yields``) when it returns a value.
  Properties are exempt (their one line says what they are).

Each checker is also run on a deliberate violation, so a checker that finds nothing cannot pass.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "sdfric_ros"
MAX_LINES = 60
REASON = "Long on purpose:"


def _functions(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node


def long_functions(source: str, where: str = "<source>") -> list[str]:
    """The functions of ``source`` over MAX_LINES lines of code without a reason in their docstring."""
    found = []
    for f in _functions(ast.parse(source)):
        body = f.body
        has_doc = isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str)
        start = (body[1].lineno if len(body) > 1 else body[0].end_lineno + 1) if has_doc else body[0].lineno
        lines = f.end_lineno - start + 1
        if lines > MAX_LINES and REASON not in (ast.get_docstring(f) or ""):
            found.append(f"{where}:{f.lineno} {f.name}: {lines} lines")
    return found


def _is_property(f: ast.FunctionDef) -> bool:
    return any((isinstance(d, ast.Name) and d.id in ("property", "cached_property"))
               or (isinstance(d, ast.Attribute) and d.attr in ("setter", "deleter")) for d in f.decorator_list)


def missing_sections(source: str, where: str = "<source>") -> list[str]:
    """Public functions and methods of ``source`` whose docstring lacks a numpydoc section they need."""
    found = []
    for node in ast.parse(source).body:
        if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            items = [m for m in node.body if isinstance(m, ast.FunctionDef) and not m.name.startswith("_")]
        elif isinstance(node, ast.FunctionDef) and not node.name.startswith("_"):
            items = [node]
        else:
            continue
        for f in items:
            if _is_property(f):
                continue
            doc = ast.get_docstring(f) or ""
            a = f.args
            takes = [x for x in a.posonlyargs + a.args + a.kwonlyargs if x.arg not in ("self", "cls")]
            returns = f.returns is not None and not (isinstance(f.returns, ast.Constant) and f.returns.value is None)
            need = []
            if not doc:
                need.append("a docstring")
            if (takes or a.vararg or a.kwarg) and "Parameters\n----------" not in doc:
                need.append("Parameters")
            if returns and "Returns\n-------" not in doc and "Yields\n------" not in doc:
                need.append("Returns")
            if need:
                found.append(f"{where}:{f.lineno} {f.name} needs {', '.join(need)}")
    return found


def test_no_function_is_long_without_a_reason():
    found = [row for path in sorted(PACKAGE.rglob("*.py"))
             for row in long_functions(path.read_text(), str(path.relative_to(PACKAGE.parent)))]
    assert not found, "\n".join(found)


def test_public_functions_of_core_and_bags_have_numpydoc_sections():
    found = [row for sub in ("core", "bags") for path in sorted((PACKAGE / sub).glob("*.py"))
             for row in missing_sections(path.read_text(), str(path.relative_to(PACKAGE.parent)))]
    assert not found, "\n".join(found)


def test_the_length_check_finds_a_long_function_and_accepts_a_reason():
    body = "".join(f"    x{k} = {k}\n" for k in range(MAX_LINES + 1))
    long = f'def f():\n    """Short summary."""\n{body}'
    assert long_functions(long) == [f"<source>:1 f: {MAX_LINES + 1} lines"]
    assert long_functions(long.replace("Short summary.", f"Summary.\n\n    {REASON} one loop.")) == []
    assert long_functions(f'def g():\n    """Doc."""\n{body[:-len(body) // (MAX_LINES + 1)]}') == []


def test_the_section_check_finds_what_is_missing():
    source = '''
def documented(a: float) -> float:
    """Twice a.

    Parameters
    ----------
    a : float

    Returns
    -------
    float
    """
    return 2 * a


def bare(a: float) -> float:
    """Twice a."""
    return 2 * a


class Thing:
    @property
    def size(self) -> int:
        return 1

    def scale(self, k: float) -> None:
        pass

    def _private(self, k: float) -> float:
        return k
'''
    assert missing_sections(source) == ["<source>:16 bare needs Parameters, Returns",
                                        "<source>:26 scale needs a docstring, Parameters"]
