"""Damaged or conflicting run directories: reported, never silently dropped or overwritten."""

from __future__ import annotations

import json

import pytest

from spalp.experiments import toy  # noqa: F401 (registers the toy run kind)
from spalp.experiments.config import sweep_config
from spalp.experiments.sweep import run_sweep

pd = pytest.importorskip("pandas")
from spalp.experiments.results import (  # noqa: E402
    aggregate_results,
    damaged_runs,
    load_results,
)

SWEEP = {"kind": "toy", "length": 300, "seeds": [0, 1, 2], "teachers": ["random"]}


@pytest.fixture
def sweep(tmp_path):
    out = tmp_path / "sweep"
    assert run_sweep(sweep_config(SWEEP).specs, out, jobs=1, progress=False).ok
    return out


def _seed_dir(out, seed):
    return next((out / "runs").glob(f"*/*/seed{seed}"))


@pytest.mark.parametrize("damage", ["{not json", "[1, 2]", '{"kind": "toy"}', ""])
def test_results_report_a_run_with_a_damaged_config(sweep, damage):
    (_seed_dir(sweep, 0) / "config.json").write_text(damage)
    df = load_results(sweep)
    assert len(df) == 3  # not dropped
    assert sorted(df["status"]) == ["damaged", "ok", "ok"]
    (problem,) = damaged_runs(df)
    assert "seed0" in problem and "config.json" in problem
    agg = aggregate_results(df)
    assert agg["n"].tolist() == [2]  # the two readable runs are still aggregated


@pytest.mark.parametrize("damage", ["{truncated", '"a string"', '{"final_mastered": [1'])
def test_one_bad_summary_does_not_abort_the_table(sweep, damage):
    (_seed_dir(sweep, 1) / "summary.json").write_text(damage)
    df = load_results(sweep)
    assert sorted(df["status"]) == ["damaged", "ok", "ok"]
    (problem,) = damaged_runs(df)
    assert "seed1" in problem and "summary.json" in problem
    assert aggregate_results(df)["n"].tolist() == [2]


def test_a_refused_sweep_leaves_sweep_json_as_it_was(sweep):
    before = (sweep / "sweep.json").read_bytes()
    longer = sweep_config({**SWEEP, "length": 400}).specs
    with pytest.raises(ValueError, match="another spec"):
        run_sweep(longer, sweep, jobs=1, progress=False)
    assert (sweep / "sweep.json").read_bytes() == before
    assert json.loads(before)["runs"]


def test_results_command_names_damaged_runs(sweep, capsys):
    from spalp.cli import main

    (_seed_dir(sweep, 2) / "summary.json").write_text("{truncated")
    assert main(["results", str(sweep)]) == 0
    captured = capsys.readouterr()
    assert "| 2 |" in captured.out  # the two readable runs
    assert "1 damaged" in captured.out
    assert "seed2" in captured.err and "summary.json" in captured.err
