"""The integrations stay light: nothing heavy is imported until an adapter module is."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("syllabus", "gymnasium", "torch", "ray", "pettingzoo", "matplotlib")


def _imported_after(statement: str) -> list[str]:
    code = f"import sys; {statement}; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return [m for m in out.stdout.strip().split(",") if m]


def test_import_spalp_integrations_imports_no_heavy_library() -> None:
    assert _imported_after("import spalp, spalp.integrations, spalp.envs") == []
