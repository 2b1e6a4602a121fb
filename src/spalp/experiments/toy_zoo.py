"""The toy zoo: every teacher on the toy rows, analysed as docs/results/toy_zoo_plan.md fixes it.

Input: the per-run data of ``bash docs/results/configs/toy_zoo.sh`` (``data/toy_zoo.csv`` and its
curves, :mod:`spalp.experiments.data`). Per row and teacher, the mean ± SE and a 95 % BCa interval
of the final % mastered (primary) and the mean % mastered over the curve's points (secondary);
per row, every teacher against ALP-GMM and against random (Welch, BCa interval of the
difference), Holm's correction over the whole family of each metric; the exact permutation test
beside comparisons where one value holds most of the pooled values; a summary per teacher.
Only rows where every teacher has every seed are analysed (the plan's rule for partial results).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from spalp.experiments.data import Curves
from spalp.experiments.stats import (
    Comparison,
    compare_family,
    mean_interval,
    mostly_tied,
    permutation_p,
    share_at,
)

__all__ = ["METRICS", "REFERENCES", "ROWS", "TEACHERS", "mean_mastered", "mid_ranks", "report",
           "teacher_metrics"]

#: The plan's rows, in its order.
ROWS = ("d2-linear-notl", "d2-linear-tl", "d2-sigmoid-notl", "d2-sigmoid-tl", "d3-linear-notl",
        "d3-linear-tl", "d3-sigmoid-notl", "d3-sigmoid-tl", "d2c20", "d3c8", "d2c20t4")  # fmt: skip
#: The plan's teachers, in its order.
TEACHERS = ("random", "alp-gmm", "spalp", "riac", "covar-gmm", "adr", "spdl", "currot",
            "goal-gan", "setter-solver")  # fmt: skip
#: Every other teacher is compared with each of these, per row.
REFERENCES = ("alp-gmm", "random")
#: metric -> what the tables call it (the first is the primary).
METRICS = {"final_mastered": "final % mastered", "mean_mastered": "mean % mastered"}
#: Points of a complete toy curve (0, 1000, ..., 40 000 episodes).
CURVE_POINTS = 41
SEEDS = 10

Values = dict[tuple[str, str], np.ndarray]


def mean_mastered(rows: Sequence[dict[str, Any]], curves: Curves) -> list[dict[str, Any]]:
    """``rows`` with ``mean_mastered``: the mean of each run's curve points (``ValueError``
    naming a run whose curve is not complete)."""
    out = []
    for row in rows:
        _, y = curves.get((row["split"], row["run"]), (np.zeros(0), np.zeros(0)))
        if y.size != CURVE_POINTS:
            raise ValueError(f"run {row['run']}: {y.size} curve points, expected {CURVE_POINTS}")
        out.append({**row, "mean_mastered": float(np.mean(y))})
    return out


def _values(rows: Sequence[dict[str, Any]], metric: str) -> Values:
    groups: dict[tuple[str, str], list[tuple[int, float]]] = {}
    for r in rows:
        groups.setdefault((r["env"], r["teacher_name"]), []).append((r["seed"], float(r[metric])))
    return {k: np.array([v for _, v in sorted(g)]) for k, g in groups.items()}


def _complete(values: Values) -> list[str]:
    return [row for row in ROWS
            if all(values.get((row, t), np.zeros(0)).size == SEEDS for t in TEACHERS)]  # fmt: skip


def _family(values: Values, rows: Sequence[str]) -> dict[str, Comparison]:
    pairs = {f"{row} | {t} - {ref}": (values[(row, t)], values[(row, ref)])
             for row in rows for ref in REFERENCES for t in TEACHERS if t != ref}  # fmt: skip
    return compare_family(pairs)


def _cell(v: np.ndarray) -> str:
    low, high = mean_interval(v)
    return f"{v.mean():.2f} ± {v.std(ddof=1) / np.sqrt(v.size):.2f} [{low:.1f}, {high:.1f}]"


def _vs(c: Comparison) -> str:
    star = "**" if c.p_holm < 0.05 else ""
    return f"{star}{c.difference:+.2f}{star} ({c.p_holm:.2g})"


def _row_table(row: str, values: dict[str, Values], families: dict[str, dict]) -> list[str]:
    head = ["teacher"] + [f"{name} (mean ± SE [95 % BCa])" for name in METRICS.values()]
    head += [f"{name}: - {ref} (Holm p)" for name in ("final", "mean") for ref in REFERENCES]
    lines = [f"### {row}", "", "| " + " | ".join(head) + " |",
             "|---|" + "---:|" * (len(head) - 1)]  # fmt: skip
    for t in TEACHERS:
        cells = [_cell(values[m][(row, t)]) for m in METRICS]
        for m in METRICS:
            cells += ["" if t == ref else _vs(families[m][f"{row} | {t} - {ref}"])
                      for ref in REFERENCES]  # fmt: skip
        lines.append(f"| {t} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _ties(values: Values, family: dict[str, Comparison]) -> list[str]:
    lines = []
    for name, c in family.items():
        row, pair = name.split(" | ")
        t, ref = pair.split(" - ")
        a, b = values[(row, t)], values[(row, ref)]
        if mostly_tied(a, b):
            (ka, na), (kb, nb) = share_at(a), share_at(b)
            lines.append(f"| {row} | {t} - {ref} | {c.difference:+.2f} | {ka}/{na} | {kb}/{nb} "
                         f"| {permutation_p(a, b):.3g} |")  # fmt: skip
    head = ["", "Comparisons where one value holds more than half of the pooled 20 (final % "
            "mastered): the runs at 100 % per side and the exact permutation test (uncorrected):",
            ""]  # fmt: skip
    if not lines:
        return [*head, "none."]
    return [*head, "| row | pair | difference | at 100 % (teacher) | at 100 % (reference) | "
            "exact permutation p |", "|---|---|---:|---:|---:|---:|", *lines]


def _summary(values: Values, family: dict[str, Comparison], rows: Sequence[str]) -> list[str]:
    ranks: dict[str, list[float]] = {t: [] for t in TEACHERS}
    for row in rows:
        means = np.array([values[(row, t)].mean() for t in TEACHERS])
        order = (-means).argsort(kind="stable").argsort()  # 0 = best; ties: plan order
        for t, rank in zip(TEACHERS, order, strict=True):
            ranks[t].append(float(rank) + 1.0)
    head = ["teacher", "mean rank (1 = best)"] + [f"{side} {ref}" for ref in REFERENCES
                                                  for side in ("above", "below")]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for t in TEACHERS:
        cells = [f"{np.mean(ranks[t]):.1f}"]
        for ref in REFERENCES:
            found = {row: family[f"{row} | {t} - {ref}"] for row in rows} if t != ref else {}
            for sign in (1, -1):
                hits = [row for row, c in found.items() if c.p_holm < 0.05
                        and sign * c.difference > 0]  # fmt: skip
                listed = f" ({', '.join(hits)})" if hits else ""
                cells.append(f"{len(hits)}{listed}" if t != ref else "")
        lines.append(f"| {t} | " + " | ".join(cells) + " |")
    return lines


def _prepared(rows: Sequence[dict[str, Any]],
              curves: Curves) -> tuple[dict[str, Values], list[str]]:
    """Per metric, the values of every (row, teacher); and the rows complete for every teacher."""
    with_mean = mean_mastered(rows, curves)
    values = {m: _values(with_mean, m) for m in METRICS}
    return values, _complete(values["final_mastered"])


def report(rows: Sequence[dict[str, Any]], curves: Curves) -> str:
    """The plan's tables (Markdown) from the zoo's run rows and curves."""
    values, complete = _prepared(rows, curves)
    missing = [row for row in ROWS if row not in complete]
    families = {m: _family(values[m], complete) for m in METRICS}
    n = len(families["final_mastered"])
    lines = [f"Rows analysed: {len(complete)} of {len(ROWS)}"
             + (f" (incomplete, not analysed: {', '.join(missing)})" if missing else "")
             + f"; {n} comparisons per metric, Holm over each family. Cells: difference of means "
             "(Holm p), bold where Holm p < 0.05.", "",
             "Per teacher, over the analysed rows: mean rank of its final % mastered, and the rows "
             "where it is significantly (Holm p < 0.05) above / below ALP-GMM and random:", ""]
    lines += _summary(values["final_mastered"], families["final_mastered"], complete)
    lines.append("")
    for row in complete:
        lines += _row_table(row, values, families)
    lines += _ties(values["final_mastered"], families["final_mastered"])
    return "\n".join(lines) + "\n"


def mid_ranks(rows: Sequence[dict[str, Any]], curves: Curves) -> str:
    """Mean rank of every teacher over the complete rows, ties sharing the mean of their ranks
    (``scipy.stats.rankdata``, "average"), for both metrics (Markdown).

    Descriptive and not in the plan: its summary breaks ties of the final % mastered in the
    plan's teacher order, which decides the ranks of a row where several teachers end at 100 %;
    here tied teachers share one rank, and the mean % mastered ranks their speed.
    """
    from scipy.stats import rankdata

    values, complete = _prepared(rows, curves)
    ranks = {m: np.mean([rankdata([-values[m][(row, t)].mean() for t in TEACHERS])
                         for row in complete], axis=0) for m in METRICS}  # fmt: skip
    head = ["teacher"] + [f"mean rank, {name} (ties share)" for name in METRICS.values()]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * len(METRICS)]
    for i, t in enumerate(TEACHERS):
        lines.append(f"| {t} | " + " | ".join(f"{ranks[m][i]:.2f}" for m in METRICS) + " |")
    return "\n".join([f"Over {len(complete)} rows (1 = best):", "", *lines]) + "\n"


#: The final teacher metrics that docs/results/toy_zoo.md cites: (teacher, metric) in its order.
CITED_METRICS = (("adr", "mean_width_fraction"), ("spdl", "kl_to_target"),
                 ("goal-gan", "n_trainings"), ("goal-gan", "n_skipped_trainings"),
                 ("goal-gan", "n_goids"), ("goal-gan", "n_labelled"))  # fmt: skip


def _num(x: float) -> str:
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}"


def teacher_metrics(rows: Sequence[dict[str, Any]],
                    cited: Sequence[tuple[str, str]] = CITED_METRICS) -> str:
    """Per row, the median [min, max] over seeds of each cited final teacher metric (the data's
    ``teacher_<metric>`` columns; Markdown). Descriptive, as the plan has them: they say what a
    teacher did and are not tested. ``ValueError`` when a run lacks a cited metric."""
    def cell(row: str, teacher: str, metric: str) -> str:
        runs = [r for r in rows if r["env"] == row and r["teacher_name"] == teacher]
        try:
            v = np.array([float(r[f"teacher_{metric}"]) for r in runs])
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"{row}: a {teacher} run has no number teacher_{metric}") from None
        if not v.size or not np.isfinite(v).all():
            raise ValueError(f"{row}: no finite teacher_{metric} for {teacher}")
        return f"{_num(np.median(v))} [{_num(v.min())}, {_num(v.max())}]"

    present = [row for row in ROWS if any(r["env"] == row for r in rows)]
    head = ["row"] + [f"{t}: {m}" for t, m in cited]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * len(cited)]
    for row in present:
        lines.append(f"| {row} | " + " | ".join(cell(row, t, m) for t, m in cited) + " |")
    return "Median [min, max] over the seeds of each final teacher metric:\n\n" + \
        "\n".join(lines) + "\n"
