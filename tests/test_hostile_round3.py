"""Round 3 of the hostile-input suite: stopped runs, Ray settings, failure notes of the CLI."""

from __future__ import annotations

import pytest

from spalp.cli import _report_failures
from spalp.experiments import toy  # noqa: F401 (registers the toy run kind)
from spalp.experiments.config import sweep_config
from spalp.experiments.runs import RUN_KINDS, execute_run
from spalp.experiments.sweep import SweepResult

BASE = {"kind": "toy", "length": 100, "seeds": [0], "teachers": ["random"]}


def test_a_stopped_run_writes_no_failed_json(tmp_path, monkeypatch):
    (spec,) = sweep_config(BASE).specs

    def stopped(*args, **kwargs):
        raise SystemExit(143)  # SIGTERM, as Ray turns it into SystemExit

    monkeypatch.setitem(RUN_KINDS, "toy", stopped)
    with pytest.raises(SystemExit):
        execute_run(spec, tmp_path / "run")
    assert not (tmp_path / "run" / "failed.json").exists()


def test_a_run_that_raises_still_writes_failed_json(tmp_path, monkeypatch):
    (spec,) = sweep_config(BASE).specs

    def broken(*args, **kwargs):
        raise ValueError("boom")

    monkeypatch.setitem(RUN_KINDS, "toy", broken)
    with pytest.raises(ValueError, match="boom"):
        execute_run(spec, tmp_path / "run")
    assert (tmp_path / "run" / "failed.json").is_file()


@pytest.mark.parametrize("value", [-1, 2.5, True, "3", 101])
def test_ray_max_retries_is_checked(value):
    with pytest.raises(ValueError, match="max_retries"):
        sweep_config({**BASE, "ray": {"max_retries": value}})


def test_ray_max_retries_reaches_the_backend():
    assert sweep_config({**BASE, "ray": {"max_retries": 0}}).ray == {"max_retries": 0}


def _result(errors):
    (spec,) = sweep_config(BASE).specs
    return SweepResult(specs=[spec], summaries=[], failures=[(spec, e) for e in errors],
                       skipped=0, previously_failed=0)  # fmt: skip


def test_failure_notes_tell_system_failures_from_raised_runs(capsys):
    assert _report_failures(_result(["system failure, not an error of the run (x)"])) == 1
    err = capsys.readouterr().err
    assert "runs them again" in err and "keeps runs that raised failed" not in err
    assert _report_failures(_result(["ValueError('boom')"])) == 1
    err = capsys.readouterr().err
    assert "--retry-failed" in err and "runs them again" not in err
