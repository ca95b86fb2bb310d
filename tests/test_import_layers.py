"""One-way imports: a module of slam2d imports only from its own layer's package or lower layers.

Data flows readers -> preprocessing -> estimators -> maps -> writers; the import layers below
are the order in which the code may depend on itself (an estimator builds maps, so maps sit
below estimators; a writer writes results, so io sits above them). Every import counts, also
the ones inside functions and under ``TYPE_CHECKING``: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "slam2d"

#: lowest first; a package may import its own package and the packages of lower layers only
LAYERS: list[list[str]] = [
    ["errors", "geometry", "kernels", "signals", "threads", "timing"],
    ["config"],
    ["types"],
    ["sensors", "motion"],
    ["maps"],
    ["matching"],
    ["localization"],
    ["estimator"],
    ["filters", "graph"],
    ["estimators"],
    ["io"],
    ["sim"],
    ["analysis"],
    ["reporting", "pipeline", "report_html", "live_view"],
    ["remap", "api", "resume", "lifelong", "compare", "viz_commands"],
    ["cli", "sweep"],
    ["entry"],
]
RANK = {name: i for i, layer in enumerate(LAYERS) for name in layer}


def _unit(module: str) -> str:
    """``slam2d.maps.grid`` -> ``maps``; ``slam2d.cli`` -> ``cli``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, imported slam2d unit) for every import of ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "slam2d":
                out += [(node.lineno, a.name) for a in node.names]
            elif node.module.startswith("slam2d."):
                out.append((node.lineno, _unit(node.module)))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, _unit(a.name)) for a in node.names if a.name.startswith("slam2d.")]
    return out


def _violations() -> list[str]:
    bad: list[str] = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC)
        unit = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        if unit in ("__init__", "__main__"):
            continue
        assert unit in RANK, f"{rel}: package {unit!r} has no layer in LAYERS (add it)"
        for line, target in _imports(path):
            if target == unit or target == "__version__":
                continue
            assert target in RANK, f"{rel}:{line}: imports {target!r}, which has no layer"
            if RANK[target] > RANK[unit]:
                where = f"{rel}:{line}: {unit} (layer {RANK[unit]})"
                bad.append(f"{where} imports {target} (layer {RANK[target]})")
    return bad


def test_no_module_imports_a_higher_layer() -> None:
    bad = _violations()
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


def test_the_layer_check_catches_an_upward_import(tmp_path: Path) -> None:
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from slam2d.cli import app\n    from slam2d import geometry\n")
    assert _imports(f) == [(2, "cli"), (3, "geometry")]
    assert RANK["cli"] > RANK["maps"] > RANK["geometry"]
