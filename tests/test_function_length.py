"""No function in src/ is longer than 80 lines, except numba kernels that say why in one comment.

A long kernel carries a comment line starting ``# long kernel:`` directly above its decorator:
numba compiles one function into one loop nest, and splitting a hot loop into calls can cost
more than the readability gains.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "slam2d"
LIMIT = 80


def _long_functions() -> list[str]:
    bad: list[str] = []
    for path in sorted(SRC.rglob("*.py")):
        lines = path.read_text(encoding="utf-8").splitlines()
        for node in ast.walk(ast.parse("\n".join(lines))):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            length = (node.end_lineno or node.lineno) - node.lineno + 1
            if length <= LIMIT:
                continue
            jit = any("jit" in ast.unparse(d) for d in node.decorator_list)
            first = min([d.lineno for d in node.decorator_list] + [node.lineno])
            says_why = first >= 2 and lines[first - 2].strip().startswith("# long kernel:")
            if not (jit and says_why):
                bad.append(f"{path.relative_to(SRC)}:{node.lineno} {node.name}: {length} lines")
    return bad


def test_functions_are_at_most_80_lines() -> None:
    bad = _long_functions()
    assert not bad, "split these (or, for a numba kernel, say why above it):\n" + "\n".join(bad)
