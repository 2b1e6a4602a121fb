"""The numbers do not move: a short toy sweep and a short SAC run reproduce main at 30dcde2.

``tests/golden/main_30dcde2.json`` was written by ``tests/golden/record.py`` (its docstring has
the command) on the code before the records-layer redesign. Integers must match exactly; floats
to 1e-9 relative (the stored numbers are exact for this machine's BLAS; the margin only absorbs
another CPU's rounding, far below any change of behaviour). Fit windows (``fit<i>_X``) are
compared to 1e-6: main stored them as float32, the records layer as float64.
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

GOLDEN = Path(__file__).parent / "golden"
DATA = json.loads((GOLDEN / "main_30dcde2.json").read_text())
_spec = importlib.util.spec_from_file_location("golden_record", GOLDEN / "record.py")
record = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(record)


def _close(actual, expected, what):
    if isinstance(expected, dict) and "curve" in expected and "fits" not in expected:
        assert len(actual.pop("fits", [])) == 0, what  # a teacher that never fits: empty log
        actual.pop("mixtures", None)
    if what.endswith(".mixtures") or re.search(r"\.fits\[\d+\]$", what):
        actual = {k: v for k, v in actual.items() if k in expected}  # newer files hold more
    if what.endswith("_X"):  # (shape, column sums): main stored the window as float32
        assert actual[0] == expected[0], what
        np.testing.assert_allclose(actual[1], expected[1], rtol=1e-6, err_msg=what)
        return
    if isinstance(expected, dict):
        assert sorted(actual) == sorted(expected), what
        for key in expected:
            _close(actual[key], expected[key], f"{what}.{key}")
    elif isinstance(expected, list):
        assert len(actual) == len(expected), what
        for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
            _close(a, e, f"{what}[{i}]")
    elif isinstance(expected, int) and not isinstance(expected, bool):
        assert actual == expected, what
    else:
        np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=1e-12, err_msg=what)


def test_toy_sweep_reproduces_main(tmp_path):
    _close(record._toy(tmp_path / "toy"), DATA["toy"], "toy")


def test_sac_run_reproduces_main(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("Box2D")
    # main evaluated on our own test set; the original code's 50 tasks are the default since.
    evaluation = {**record.RL_CONFIG["evaluation"], "test_set": "spalp"}
    monkeypatch.setattr(record, "RL_CONFIG", {**record.RL_CONFIG, "evaluation": evaluation})
    _close(record._rl(tmp_path / "rl"), DATA["rl"], "rl")
