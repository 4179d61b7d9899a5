"""The shape rules of issue 21 that a test can hold: no function body over 80 lines."""

from __future__ import annotations

import ast
from pathlib import Path

import caltennis_data

PACKAGE = Path(caltennis_data.__file__).parent
MAX_BODY_LINES = 80


def _body_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines of the body, without the docstring (as formatted by ruff)."""
    body = fn.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        if isinstance(body[0].value.value, str):
            body = body[1:]
    return body[-1].end_lineno - body[0].lineno + 1 if body else 0


def long_functions(root: Path = PACKAGE, limit: int = MAX_BODY_LINES) -> list[tuple[str, str, int]]:
    """(module path, function name, body lines) of every function over ``limit`` lines."""
    found = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _body_lines(node) > limit:
                found.append((str(path.relative_to(root)), node.name, _body_lines(node)))
    return found


def test_no_function_is_over_80_lines():
    assert long_functions() == []


def test_the_counter_sees_a_long_function(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(81))
    (tmp_path / "m.py").write_text(f'def f():\n    """Doc."""\n{body}\n\n\ndef g():\n    return 1\n')
    assert long_functions(tmp_path) == [("m.py", "f", 81)]
