"""``spalp results`` on hostile run folders: every damaged run listed, never a number, never
dropped; huge numbers printed sanely; table files that would destroy records refused."""

from __future__ import annotations

import json
import math
import shutil
import warnings

import pytest

from spalp.cli import main
from spalp.experiments import toy  # noqa: F401 (registers the toy run kind)
from spalp.experiments.config import sweep_config
from spalp.experiments.results import (
    aggregate_rows,
    damaged_runs,
    format_table,
    interval,
    load_rows,
    summary_rows,
)
from spalp.experiments.sweep import run_sweep

SWEEP = {"kind": "toy", "length": 300, "seeds": [0, 1, 2], "teachers": ["random"]}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("hostile-results") / "sweep"
    assert run_sweep(sweep_config(SWEEP).specs, out, jobs=1, progress=False).ok
    return out


@pytest.fixture
def sweep(finished, tmp_path):
    out = tmp_path / "sweep"
    shutil.copytree(finished, out)
    return out


def _seed_dir(out, seed):
    return next((out / "runs").glob(f"*/*/seed{seed}"))


def _set_metric(run_dir, text, key="final_mastered"):
    path = run_dir / "summary.json"
    data = json.loads(path.read_text())
    assert key in data
    data[key] = "@@"
    path.write_text(json.dumps(data).replace('"@@"', text))


def _results(capsys, *argv):
    code = main(["results", *map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


BAD_METRICS = ["NaN", "Infinity", "-Infinity", '"nan"', '"inf"', '"lots"', '"0.5"', "true",
               "false", "null", "[1, 2]", '{"a": 1}', "1e999", "1" + "0" * 400]  # fmt: skip


@pytest.mark.parametrize("bad", BAD_METRICS)
def test_a_metric_that_is_not_a_finite_number_makes_the_run_damaged(sweep, capsys, bad):
    _set_metric(_seed_dir(sweep, 1), bad)
    rows = load_rows(sweep)
    assert [r["status"] for r in rows].count("damaged") == 1
    (problem,) = damaged_runs(rows)
    assert "seed1" in problem and "summary.json" in problem and "final_mastered" in problem
    assert "finite number" in problem
    assert aggregate_rows(rows)[0]["n"] == 2  # the two readable runs, nothing else
    code, out, err = _results(capsys, sweep)
    assert code == 0
    assert "3 runs: 2 finished, 0 failed, 0 unfinished, 1 damaged" in out
    assert "| 2 | 0 |" in out
    assert "seed1" in err and "summary.json" in err and "final_mastered" in err


def test_a_bad_value_of_another_metric_or_of_algo_is_damage_too(sweep):
    _set_metric(_seed_dir(sweep, 0), '"many"', key="n_fits")
    summary = _seed_dir(sweep, 2) / "summary.json"
    summary.write_text(json.dumps({**json.loads(summary.read_text()), "algo": 3}))
    problems = damaged_runs(load_rows(sweep))
    assert len(problems) == 2
    assert "n_fits" in problems[0] and "'many'" in problems[0]
    assert "algo must be a non-empty string, got 3" in problems[1]


def test_valid_integer_metrics_and_algo_are_kept(sweep):
    summary = _seed_dir(sweep, 2) / "summary.json"
    summary.write_text(json.dumps({**json.loads(summary.read_text()), "algo": "sac"}))
    rows = load_rows(sweep)
    assert not damaged_runs(rows)
    assert rows[2]["algo"] == "sac" and rows[2]["n_fits"] == 0.0


def test_huge_values_are_printed_in_a_few_digits(sweep, capsys):
    for seed in (0, 1):
        _set_metric(_seed_dir(sweep, seed), "1e308")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warnings either
        code, out, err = _results(capsys, sweep)
    assert code == 0 and err == ""
    (line,) = [row for row in out.splitlines() if row.startswith("| toy")]
    assert line == "| toy | d2-linear-notl | random | 6.667e+307 ± 3.333e+307 | 3 | 0 |"


def test_interval_of_values_near_the_float_limit_is_finite():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mean, se, *_ = interval([1e308, 1e308, 1.7e308])
    assert mean == pytest.approx(1.2333e308, rel=1e-4) and math.isfinite(se)
    assert interval([1.0, 2.0, 4.0]) == pytest.approx((7 / 3, 0.8819171, -1.4612, 6.1279), 1e-4)


def test_the_normal_table_format_is_unchanged():
    agg = [{"kind": "toy", "env": "e", "teacher": "t", "n": 3, "failed": 1,
            "m_mean": 12.345, "m_se": 0.5}, {"kind": "toy", "env": "e", "teacher": "u",
            "n": 1, "failed": 0, "m_mean": 999_999_999_999.0, "m_se": math.nan},
           {"kind": "toy", "env": "e", "teacher": "v", "n": 0, "failed": 2,
            "m_mean": math.nan, "m_se": math.nan}]  # fmt: skip
    assert format_table(agg, ["m"], ["kind", "env", "teacher"]) == (
        "| kind | env | teacher | m (mean ± SE) | n | failed |\n"
        "|---|---|---|---:|---:|---:|\n"
        "| toy | e | t | 12.35 ± 0.50 | 3 | 1 |\n"
        "| toy | e | u | 999999999999.00 ± n/a | 1 | 0 |\n"
        "| toy | e | v | n/a | 0 | 2 |\n"
    )


def test_a_run_without_config_json_is_listed_as_damaged(sweep, capsys):
    (_seed_dir(sweep, 0) / "config.json").unlink()
    rows = load_rows(sweep)
    assert len(rows) == 3
    (problem,) = damaged_runs(rows)
    assert "seed0" in problem and "config.json is missing" in problem
    assert "summary.json" in problem
    code, out, err = _results(capsys, sweep)
    assert code == 0 and "3 runs: 2 finished, 0 failed, 0 unfinished, 1 damaged" in out
    assert "config.json is missing" in err


def test_a_failed_run_without_config_json_is_listed_as_damaged(sweep):
    run = _seed_dir(sweep, 0)
    (run / "config.json").unlink()
    (run / "summary.json").unlink()
    (run / "failed.json").write_text('{"error": "boom"}')
    (problem,) = damaged_runs(load_rows(sweep))
    assert "config.json is missing" in problem and "failed.json" in problem


def test_a_config_json_that_is_a_directory_is_damage(sweep):
    run = _seed_dir(sweep, 2)
    (run / "config.json").unlink()
    (run / "config.json").mkdir()
    (problem,) = damaged_runs(load_rows(sweep))
    assert "seed2" in problem and "config.json is not a file" in problem


def test_the_train_dir_of_a_sweep_run_without_config_is_not_a_run_of_its_own(sweep):
    run = _seed_dir(sweep, 1)
    (run / "config.json").unlink()
    (run / "train").mkdir()
    (run / "train" / "run.json").write_text('{"env": "point-mass", "teacher": "random"}')
    rows = load_rows(sweep)
    assert len(rows) == 3 and len(damaged_runs(rows)) == 1


@pytest.mark.parametrize(
    "spec",
    [{"labels": [1, 2]}, {"teacher": {"name": "random", "options": [1]}}, {"env": [1]}],
)
def test_a_config_json_with_a_list_for_a_table_is_damage_not_a_traceback(sweep, spec):
    path = _seed_dir(sweep, 0) / "config.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **spec}))
    (problem,) = damaged_runs(load_rows(sweep))
    assert "seed0" in problem and "config.json" in problem


def _train_dir(tmp_path, summary_text):
    run = tmp_path / "train-run"
    run.mkdir()
    settings = {"env": "point-mass", "teacher": "random", "seed": 0, "steps": 100}
    (run / "run.json").write_text(json.dumps(settings))
    (run / "summary.json").write_text(summary_text)
    return run


def test_a_train_dir_with_a_corrupt_summary_lists_it_and_prints_the_empty_table(
    tmp_path, capsys
):
    run = _train_dir(tmp_path, "{truncated")
    code, out, err = _results(capsys, run)
    assert code == 0
    assert out.startswith("| kind | env | teacher | n | failed |\n|---|---|---|---:|---:|\n")
    assert "1 runs: 0 finished, 0 failed, 0 unfinished, 1 damaged" in out
    assert "summary.json is not valid JSON" in err
    code, out, err = _results(capsys, run, "--by", "teacher", "--metric", "final_mastered")
    assert code == 0 and "1 damaged" in out and "summary.json" in err


def test_a_train_dir_with_a_nan_metric_is_damaged(tmp_path, capsys):
    run = _train_dir(tmp_path, '{"final_mastered": NaN, "algo": "ppo"}')
    code, out, err = _results(capsys, run)
    assert code == 0 and "1 damaged" in out and "final_mastered" in err


def test_csv_and_runs_csv_may_not_name_the_same_file(sweep, tmp_path, capsys):
    (tmp_path / "sub").mkdir()
    (tmp_path / "link.csv").symlink_to(tmp_path / "t.csv")
    for other in (tmp_path / "t.csv", tmp_path / "sub" / ".." / "t.csv", tmp_path / "link.csv"):
        code, out, err = _results(capsys, sweep, "--csv", tmp_path / "t.csv", "--runs-csv", other)
        assert code == 2 and out == ""
        assert "--csv" in err and "--runs-csv" in err and "same file" in err
        assert not (tmp_path / "t.csv").exists()
    (tmp_path / "t.csv").write_text("old\n")
    (tmp_path / "hard.csv").hardlink_to(tmp_path / "t.csv")
    code, _, err = _results(capsys, sweep, "--csv", tmp_path / "t.csv", "--runs-csv",
                            tmp_path / "hard.csv")  # fmt: skip
    assert code == 2 and "same file" in err and (tmp_path / "t.csv").read_text() == "old\n"
    code, _, _ = _results(capsys, sweep, "--csv", tmp_path / "a.csv", "--runs-csv",
                          tmp_path / "b.csv")  # fmt: skip
    assert code == 0 and (tmp_path / "a.csv").is_file() and (tmp_path / "b.csv").is_file()


def test_a_table_file_may_not_overwrite_a_run_record(sweep, capsys):
    summary = _seed_dir(sweep, 0) / "summary.json"
    listing = sweep / "sweep.json"
    before = summary.read_bytes(), listing.read_bytes()
    for flag, target in (("--csv", summary), ("--runs-csv", listing)):
        code, out, err = _results(capsys, sweep, flag, target)
        assert code == 2 and out == "" and flag in err and "refusing to overwrite" in err
    assert (summary.read_bytes(), listing.read_bytes()) == before
    # A new file in a run directory, or the table written again over itself, is fine.
    table = _seed_dir(sweep, 0) / "table.csv"
    for _ in range(2):
        assert _results(capsys, _seed_dir(sweep, 0), "--csv", table)[0] == 0


def test_summary_rows_of_a_sweep_leave_a_nan_metric_out_of_the_table():
    good = {"kind": "toy", "seed": 0, "labels": {"env": "e", "teacher": "t"},
            "final_mastered": 10.0}  # fmt: skip
    bad = {**good, "seed": 1, "final_mastered": math.nan}
    rows = summary_rows([good, bad])
    assert [r["status"] for r in rows] == ["ok", "damaged"]
    (problem,) = damaged_runs(rows)
    assert problem.startswith("e/t/seed1: ") and "final_mastered" in problem
    (agg,) = aggregate_rows(rows)
    assert agg["n"] == 1 and agg["final_mastered_mean"] == 10.0


def test_repeated_grouping_columns_or_metrics_are_refused(finished, capsys):
    code, out, err = _results(capsys, finished, "--by", "env", "env")
    assert code == 2 and out == "" and "--by env env repeats env" in err
    code, out, err = _results(capsys, finished, "--metric", "n_fits", "final_mastered", "n_fits")
    assert code == 2 and "--metric n_fits final_mastered n_fits repeats n_fits" in err


def test_a_string_for_by_or_metrics_is_not_split_into_letters(finished):
    rows = load_rows(finished)
    with pytest.raises(TypeError, match="by must be a list of column names, got 'env'"):
        aggregate_rows(rows, by="env")
    with pytest.raises(TypeError, match="metric must be a list of column names, got 'n_fits'"):
        aggregate_rows(rows, metrics="n_fits")
