"""The toy zoo's analysis (spalp.experiments.toy_zoo) on synthetic per-run data."""

from __future__ import annotations

import numpy as np
import pytest

from spalp.experiments.stats import holm
from spalp.experiments.toy_zoo import (
    CURVE_POINTS,
    REFERENCES,
    ROWS,
    TEACHERS,
    mean_mastered,
    mid_ranks,
    report,
    teacher_metrics,
)

X = np.arange(CURVE_POINTS) * 1000.0


def _data(rows=ROWS, final=None, drop=()):
    """Run rows and curves: teacher i ends near 10 * i % on every row (setter-solver at 100 %
    on d2-linear-tl, as ALP-GMM there)."""
    runs, curves = [], {}
    rng = np.random.default_rng(0)
    for row in rows:
        for i, teacher in enumerate(TEACHERS):
            for seed in range(1000, 1010):
                if (row, teacher, seed) in drop:
                    continue
                end = final(row, teacher, seed) if final else 10.0 * i + rng.normal()
                run = f"{row}/{teacher}/seed{seed}"
                runs.append({"run": run, "split": "all", "env": row, "teacher": teacher,
                             "teacher_name": teacher, "seed": seed, "final_mastered": end})
                curves[("all", run)] = (X, np.linspace(0.0, end, CURVE_POINTS))
    return runs, curves


def test_mean_mastered_is_the_mean_of_the_curve():
    runs, curves = _data(rows=ROWS[:1])
    out = mean_mastered(runs, curves)
    assert out[0]["mean_mastered"] == pytest.approx(runs[0]["final_mastered"] / 2)


def test_a_short_curve_is_an_error_naming_the_run():
    runs, curves = _data(rows=ROWS[:1])
    curves[("all", runs[3]["run"])] = (X[:5], np.zeros(5))
    with pytest.raises(ValueError, match=runs[3]["run"]):
        mean_mastered(runs, curves)


def test_report_counts_the_family_and_marks_separated_teachers():
    text = report(*_data())
    n = len(ROWS) * len(REFERENCES) * (len(TEACHERS) - 1)
    assert f"Rows analysed: 11 of 11; {n} comparisons per metric" in text
    # setter-solver (index 9) ends ~90 points above random on every row: above random on all 11.
    summary = next(line for line in text.splitlines() if line.startswith("| setter-solver |"))
    cells = [c.strip() for c in summary.strip("|").split("|")]
    assert cells[1] == "1.0" and cells[2].startswith("11 (") and cells[4].startswith("11 (")
    assert cells[3] == "0" and cells[5] == "0"
    assert "### d2c20t4" in text


def test_incomplete_rows_are_not_analysed():
    text = report(*_data(drop={("d3c8", "currot", 1004)}))
    assert "Rows analysed: 10 of 11 (incomplete, not analysed: d3c8)" in text
    assert "### d3c8" not in text


def test_ties_get_the_exact_permutation_test():
    def final(row, teacher, seed):
        if teacher in ("alp-gmm", "spalp"):
            return 100.0 if seed != 1000 or teacher == "alp-gmm" else 96.0
        return 20.0 + seed - 1000

    text = report(*_data(final=final))
    tie = next(line for line in text.splitlines()
               if line.startswith("| d2-linear-notl | spalp - alp-gmm |"))  # fmt: skip
    assert "| 9/10 | 10/10 |" in tie and tie.endswith("| 1 |")


def test_holm_is_over_the_whole_family():
    """The Holm p of the table equals holm() over every comparison of the metric."""
    from spalp.experiments import toy_zoo

    runs, curves = _data()
    values = toy_zoo._values(mean_mastered(runs, curves), "final_mastered")
    family = toy_zoo._family(values, ROWS)
    assert [c.p_holm for c in family.values()] == holm([c.p for c in family.values()])


def test_mid_ranks_let_tied_teachers_share_a_rank():
    def final(row, teacher, seed):  # every teacher at 100 % but random, below
        return 10.0 if teacher == "random" else 100.0

    runs, curves = _data(rows=ROWS[:2], final=final)
    table = mid_ranks(runs, curves)
    assert "Over 2 rows" in table
    lines = {line.split(" | ")[0].strip("| "): line for line in table.splitlines()[4:]}
    shared = (1 + len(TEACHERS) - 1) / 2  # ranks 1 .. 9 shared by the nine tied teachers
    for t in TEACHERS[1:]:
        assert f"| {shared:.2f} |" in lines[t]
    assert lines["random"].startswith(f"| random | {len(TEACHERS):.2f} |")


def test_mid_ranks_skip_incomplete_rows():
    runs, curves = _data(rows=ROWS[:2], drop={(ROWS[1], "adr", 1000)})
    assert mid_ranks(runs, curves).startswith("Over 1 rows")


def test_teacher_metrics_give_median_and_range_per_row():
    runs, _ = _data(rows=ROWS[:2])
    for r in runs:
        r["teacher_k"] = float(r["seed"] - 1000)  # 0 .. 9 on every row
    table = teacher_metrics(runs, cited=[("adr", "k")])
    assert "| row | adr: k |" in table
    assert f"| {ROWS[0]} | 4.5 [0, 9] |" in table and f"| {ROWS[1]} | 4.5 [0, 9] |" in table


def test_teacher_metrics_name_a_missing_or_bad_metric():
    runs, _ = _data(rows=ROWS[:1])
    with pytest.raises(ValueError, match="adr run has no number teacher_k"):
        teacher_metrics(runs, cited=[("adr", "k")])
    for r in runs:
        r["teacher_k"] = "nan"
    with pytest.raises(ValueError, match="no finite teacher_k for adr"):
        teacher_metrics(runs, cited=[("adr", "k")])
