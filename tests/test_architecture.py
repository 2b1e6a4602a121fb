"""The house stays as docs/architecture.md draws it: imports only run down the layers.

Every ``import`` of every module under ``src/spalp`` (lazy ones inside functions included) is
checked against the layer table below.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "spalp"

#: Layer of each top-level part of the package; a part may import its own layer and below.
LAYERS = {
    "_atomic": 0, "_lock": 0, "_paths": 0, "_progress": 0, "schema": 0, "tasks": 0,
    "__init__": 0,
    "teachers": 1, "envs": 1,
    "records": 2,
    "rl": 3, "integrations": 3,
    "experiments": 4,
    "plots": 5,
    "cli": 6,
}  # fmt: skip
#: Parts of one layer that must not import each other.
APART = {("teachers", "envs"), ("envs", "teachers"), ("rl", "integrations")}
#: What the plots may read: the records layer and the base (never teachers, rl or experiments).
PLOTS_MAY_IMPORT = {"records", "plots", "tasks", "_atomic", "_paths", "__init__"}


def _part(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "spalp":
        return None
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return found


def _modules():
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC)
        part = rel.parts[0].removesuffix(".py")
        yield part, rel, path


@pytest.mark.parametrize("part,rel,path", list(_modules()), ids=lambda v: str(v))
def test_imports_run_down_the_layers(part, rel, path):
    assert part in LAYERS, f"{rel}: add its part {part!r} to the layer table and the docs"
    for module in _imports(path):
        target = _part(module)
        if target is None or target == part:
            continue
        assert target in LAYERS, f"{rel} imports {module}, of no known layer"
        assert LAYERS[target] <= LAYERS[part], f"{rel} imports {module}: up the layers"
        assert (part, target) not in APART, f"{rel} imports {module}: these layers stay apart"
        if part == "plots":
            assert target in PLOTS_MAY_IMPORT, f"{rel} imports {module}: plots read records only"


#: Rooms stay small enough to read: lines per source file, lines per function.
MAX_FILE_LINES, MAX_FUNCTION_LINES = 600, 80


@pytest.mark.parametrize("part,rel,path", list(_modules()), ids=lambda v: str(v))
def test_files_and_functions_stay_small(part, rel, path):
    text = path.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= MAX_FILE_LINES, f"{rel}: split it by concern"
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            length = node.end_lineno - node.lineno + 1
            assert length <= MAX_FUNCTION_LINES, f"{rel}: {node.name} has {length} lines"
