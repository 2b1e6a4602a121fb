"""docs/integrations.md: an example per adapter, and its CARL recipe against a stand-in.

tests/test_doc_blocks.py runs the page's Python blocks as one script and checks that each prints
its ``text`` block, except the CARL recipe: CARL cannot be installed beside spalp's test
environment (it pins gymnasium < 1.0), so the page marks that block ``<!-- skip: ... -->`` and it
runs here instead, in this process, against :func:`_fake_carl` (a stand-in for the few parts of
``carl.envs.CARLPendulum`` the recipe uses) unless CARL itself is installed.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any, ClassVar

import pytest

from test_doc_blocks import ROOT, DocBlock, parse_blocks

DOC = ROOT / "docs" / "integrations.md"
BLOCKS = parse_blocks(DOC.read_text(encoding="utf-8"), "docs/integrations.md")


def _carl_blocks() -> list[DocBlock]:
    return [b for b in BLOCKS if "carl" in b.needs]


def test_the_page_has_an_example_per_adapter() -> None:
    assert len(BLOCKS) == 6
    assert [b.needs for b in BLOCKS].count(("syllabus",)) == 1
    assert all(b.output is not None for b in BLOCKS)  # each shows what it prints
    assert [b.skip is not None for b in BLOCKS] == ["carl" in b.needs for b in BLOCKS]
    assert len(_carl_blocks()) == 1  # the one block the page's script leaves out


@pytest.mark.parametrize("block", _carl_blocks(), ids=lambda b: f"line{b.line}")
def test_the_carl_recipe_runs_and_prints_what_the_page_shows(
    block: DocBlock,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
) -> None:
    if importlib.util.find_spec("carl") is None:
        _fake_carl(monkeypatch)
    monkeypatch.chdir(tmp_path)
    exec(compile(block.code, f"{DOC}:{block.line}", "exec"), {"__name__": "__docs__"})
    assert capsys.readouterr().out == block.output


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
