"""Every Python block of docs/integrations.md runs as written and prints what the page shows.

A block's first line ``# requires: a, b`` names the modules it needs: the block is skipped when one
is missing, except CARL, which cannot be installed beside spalp's test environment (it pins
gymnasium < 1.0): its recipe runs against :func:`_fake_carl`, a stand-in for the few parts of
``carl.envs.CARLPendulum`` the recipe uses. A ``text`` block right after a Python block is what
the Python block must print.
"""

from __future__ import annotations

import importlib.util
import re
import signal
import sys
import types
from pathlib import Path
from typing import Any, ClassVar

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "integrations.md"
_BLOCK = re.compile(r"```python\n(.*?)```(?:\s*```text\n(.*?)```)?", flags=re.S)
_REQUIRES = re.compile(r"#\s*requires:\s*(.+)")


def _blocks() -> list[tuple[str, str | None, tuple[str, ...]]]:
    """(code, expected output or None, required modules) of each Python block, in page order."""
    found = []
    for code, output in _BLOCK.findall(DOC.read_text(encoding="utf-8")):
        match = _REQUIRES.match(code.splitlines()[0])
        needs = tuple(m.strip() for m in match.group(1).split(",")) if match else ()
        found.append((code, output or None, needs))
    return found


BLOCKS = _blocks()


def test_the_page_has_an_example_per_adapter() -> None:
    needs = [set(n) for _, _, n in BLOCKS]
    assert len(BLOCKS) == 6
    assert {"syllabus"} in needs and {"carl"} in needs
    for code, _, _ in BLOCKS:
        compile(code, str(DOC), "exec")  # every block parses, even those skipped below


@pytest.mark.parametrize(
    ("code", "output", "needs"), BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))]
)
def test_block_runs_and_prints_what_the_page_shows(
    code: str,
    output: str | None,
    needs: tuple[str, ...],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
) -> None:
    for module in needs:
        if module == "carl" and importlib.util.find_spec("carl") is None:
            _fake_carl(monkeypatch)
        elif importlib.util.find_spec(module) is None:
            pytest.skip(f"needs {module}")
    monkeypatch.chdir(tmp_path)
    handler = signal.getsignal(signal.SIGINT)  # Syllabus's sync wrapper replaces it
    try:
        exec(compile(code, str(DOC), "exec"), {"__name__": "__docs__"})
    finally:
        signal.signal(signal.SIGINT, handler)
    if output is not None:
        assert capsys.readouterr().out == output


def _fake_carl(monkeypatch: pytest.MonkeyPatch) -> None:
    """Install a stand-in ``carl.envs.CARLPendulum``: Pendulum whose context is set per env."""
    gym = pytest.importorskip("gymnasium")

    class CARLPendulum(gym.Wrapper):
        DEFAULTS: ClassVar[dict[str, float]] = {"g": 10.0, "m": 1.0, "l": 1.0, "dt": 0.05}

        def __init__(self, contexts: dict[int, dict[str, float]] | None = None) -> None:
            super().__init__(gym.make("Pendulum-v1"))
            self.context = {**self.DEFAULTS, **(contexts or {0: {}})[0]}

        @classmethod
        def get_default_context(cls) -> dict[str, float]:
            return dict(cls.DEFAULTS)

        def reset(self, **kwargs: Any) -> tuple:
            for name, value in self.context.items():
                setattr(self.env.unwrapped, name, value)
            obs, info = self.env.reset(**kwargs)
            return {"obs": obs, "context": dict(self.context)}, {**info, "context_id": 0}

        def step(self, action: Any) -> tuple:
            obs, reward, terminated, truncated, info = self.env.step(action)
            assert (self.env.unwrapped.m, self.env.unwrapped.l) == (
                self.context["m"],
                self.context["l"],
            )
            return {"obs": obs, "context": dict(self.context)}, reward, terminated, truncated, info

    carl = types.ModuleType("carl")
    envs = types.ModuleType("carl.envs")
    envs.CARLPendulum = CARLPendulum  # type: ignore[attr-defined]
    carl.envs = envs  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "carl", carl)
    monkeypatch.setitem(sys.modules, "carl.envs", envs)
