"""The shape of the code that the import contract (lint-imports) does not check: no import cycle
between any two modules of testbed/, no function over 80 lines, no module over 500 lines unless
its docstring says why (a line starting "Over 500 lines:")."""

from __future__ import annotations

import ast
from pathlib import Path

import grimp
import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "testbed"
MAX_FUNCTION_LINES = 80
MAX_MODULE_LINES = 500


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _cycle(graph: grimp.ImportGraph) -> list[str] | None:
    """One import cycle among the modules of the graph (a list of module names), or None."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.find_modules_directly_imported_by(m)):
            if not n.startswith("testbed"):
                continue
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph.modules):
        if m.startswith("testbed") and m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_no_import_cycle_between_modules():
    graph = grimp.build_graph("testbed", cache_dir=None)
    cycle = _cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_cycle_finder_finds_a_cycle():
    graph = grimp.ImportGraph()
    for m in ("testbed", "testbed.a", "testbed.b", "testbed.c"):
        graph.add_module(m)
    graph.add_import(importer="testbed.a", imported="testbed.b")
    graph.add_import(importer="testbed.b", imported="testbed.c")
    assert _cycle(graph) is None
    graph.add_import(importer="testbed.c", imported="testbed.a")
    assert _cycle(graph) == ["testbed.a", "testbed.b", "testbed.c", "testbed.a"]


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE.parent)))
def test_functions_fit_on_a_screen(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    long = [f"{node.name} ({node.end_lineno - node.lineno + 1} lines, line {node.lineno})"
            for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {', '.join(long)}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE.parent)))
def test_modules_are_small_or_say_why(path):
    text = path.read_text(encoding="utf-8")
    n = len(text.splitlines())
    doc = ast.get_docstring(ast.parse(text)) or ""
    reason = any(line.startswith("Over 500 lines:") for line in doc.splitlines())
    assert n <= MAX_MODULE_LINES or reason, f"{n} lines and no 'Over 500 lines:' reason in the docstring"
