"""The calibration modules import one another without cycles, in the direction their package docstring draws.

Read from the source (AST), every ``import`` counts, at module level or inside a function: an
import moved into a function to dodge a cycle is still an edge here. A cycle makes the import
order decide what is defined (``manual`` once took ``CalibrationResult`` from ``pipeline``, which
imported ``manual``), and it hides which module is the lower one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import caltennis_data.calibration as calibration

PKG = Path(calibration.__file__).resolve().parent
PREFIX = "caltennis_data.calibration"


def _module(path: Path) -> str:
    return PREFIX if path.name == "__init__.py" else f"{PREFIX}.{path.stem}"


def _imports(tree: ast.AST) -> set[str]:
    """The ``caltennis_data.calibration`` modules a module's source imports (anywhere in it)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            # ``from caltennis_data.calibration import x`` may name a submodule or a name in __init__
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        out |= {n for n in names if n == PREFIX or n.startswith(PREFIX + ".")}
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the calibration modules it imports (the package itself included)."""
    modules = {_module(p): p for p in sorted(PKG.glob("*.py"))}
    return {m: _imports(ast.parse(p.read_text(), str(p))) & set(modules) - {m} for m, p in modules.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a path ``[a, b, ..., a]``, or None (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def documented_rows() -> dict[str, int]:
    """Module -> its row in the package docstring's import diagram (0 = the bottom row)."""
    doc = calibration.__doc__ or ""
    diagram = doc.split("Import direction", 1)[1].split("::", 1)[1].strip("\n").split("\n\n", 1)[0]
    rows = {}
    for row, line in enumerate(diagram.splitlines()):
        for name in line.replace("<-", "").split(","):
            rows[f"{PREFIX}.{name.strip()}"] = row
    return rows


def test_find_cycle_finds_a_cycle_and_only_a_cycle():
    # the checker itself, on graphs whose answer is known
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": {"b"}}) == ["b", "c", "b"]


def test_imports_count_function_level_ones():
    tree = ast.parse(f"def f():\n    from {PREFIX}.pipeline import CalibrationResult\n")
    assert f"{PREFIX}.pipeline" in _imports(tree)


def test_calibration_import_graph_is_acyclic():
    graph = import_graph()
    assert len(graph) >= 10 and graph[PREFIX]  # the package's modules were read
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_calibration_imports_follow_the_documented_direction():
    rows = documented_rows()
    graph = import_graph()
    assert set(rows) <= set(graph), sorted(set(rows) - set(graph))  # the diagram names real modules
    upward = [(m, n) for m, deps in graph.items() for n in deps if m in rows and n in rows and rows[n] >= rows[m]]
    assert not upward, f"imports against the direction drawn in caltennis_data/calibration/__init__.py: {upward}"
