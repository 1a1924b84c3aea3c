"""The shape of the source tree (issue 20): no module over 800 lines, no function over 80 lines.

Numba kernels (functions decorated with ``njit``) are the one exception to the function length:
a kernel is compiled as one unit, and splitting it would cost calls in its inner loop. The scan
is ``ast``-based: a function's length runs from its ``def`` line to its last line (a nested
function counts in its enclosing one as well as on its own).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
MAX_MODULE_LINES = 800
MAX_FUNCTION_LINES = 80


def _modules() -> list[Path]:
    return sorted(SRC.rglob("*.py"))


def _is_njit(decorator: ast.expr) -> bool:
    """``@njit``, ``@njit(...)``, ``@numba.njit`` or ``@numba.njit(...)``."""
    target = decorator.func if isinstance(decorator, ast.Call) else decorator
    name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", None)
    return name == "njit"


def long_functions(source: str, limit: int = MAX_FUNCTION_LINES) -> list[tuple[str, int, int]]:
    """``(name, first line, length)`` of each function over ``limit`` lines, kernels aside."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            length = (node.end_lineno or node.lineno) - node.lineno + 1
            if length > limit and not any(_is_njit(d) for d in node.decorator_list):
                found.append((node.name, node.lineno, length))
    return found


def test_the_scan_sees_src():
    assert len(_modules()) > 100 and (SRC / "abshape" / "__init__.py") in _modules()


def test_no_module_over_800_lines():
    long = {str(p.relative_to(SRC)): n for p in _modules()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert long == {}, f"modules over {MAX_MODULE_LINES} lines (split them by role): {long}"


def test_no_function_over_80_lines_outside_numba_kernels():
    long = [f"{p.relative_to(SRC)}:{line} {name} ({n} lines)" for p in _modules()
            for name, line, n in long_functions(p.read_text(encoding="utf-8"))]
    assert long == [], f"functions over {MAX_FUNCTION_LINES} lines (split them by role): {long}"


def _function(lines: int, decorator: str = "") -> str:
    body = "".join(f"    x{i} = {i}\n" for i in range(lines - 1))
    return f"{decorator}def f():\n{body}"


@pytest.mark.parametrize(("decorator", "flagged"), [
    ("", True),
    ("@njit(cache=True, nogil=True)\n", False),
    ("@numba.njit\n", False),
    ("@functools.cache\n", True),
])
def test_the_function_scan_counts_lines_and_spares_only_njit(decorator, flagged):
    assert long_functions(_function(80, decorator)) == []
    assert long_functions(_function(81, decorator)) == ([("f", 1 + decorator.count("\n"), 81)]
                                                        if flagged else [])


def test_a_nested_function_counts_in_its_enclosing_one():
    inner = "".join("    " + line + "\n" for line in _function(79).splitlines())
    source = f"def outer():\n    y = 0\n{inner}"
    assert long_functions(source) == [("outer", 1, 81)]
