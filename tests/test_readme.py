"""The README's ten-line example runs as written and does what its comments say."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from spalp.teachers import SPALP, Teacher

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_example_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) == 1, "README.md should hold exactly one Python example"
    monkeypatch.chdir(tmp_path)  # the example writes teacher.npz
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    assert "'n_fits': 4.0" in capsys.readouterr().out  # fits after episodes 250, 500, 750, 1000
    loaded = Teacher.load(tmp_path / "teacher.npz")
    assert isinstance(loaded, SPALP) and loaded.n_episodes_ == 1000
    assert (loaded.sample() == namespace["teacher"].sample()).all()  # resumes the same stream
