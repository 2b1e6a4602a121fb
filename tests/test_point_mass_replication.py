"""The point-mass replication table (spalp.experiments.point_mass_report.replication)."""

from __future__ import annotations

import numpy as np

from spalp.experiments.point_mass_report import PRIMARY, replication

TEACHERS = ("alp-gmm", "covar-gmm", "random", "riac", "spalp", "spdl")


def _rows(shift: dict[str, float], solved: dict[str, int], seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = []
    for teacher in TEACHERS:
        for i in range(20):
            rows.append({"teacher_name": teacher, "seed": i,
                         "final_target_return": 1.0 + shift.get(teacher, 0.0) + rng.normal(0, 0.1),
                         "solved": float(i < solved.get(teacher, 0))})  # fmt: skip
    return rows


def _verdicts(text: str) -> dict[tuple[str, str], str]:
    out = {}
    for line in text.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        out[(cells[0], cells[1])] = cells[-1]
    return out


def test_the_verdicts_follow_both_runs():
    first = _rows({"spdl": 8.0, "alp-gmm": 1.0}, {"spdl": 20}, seed=0)
    same = _rows({"spdl": 8.0, "alp-gmm": 1.0}, {"spdl": 20}, seed=1)
    other = _rows({"spdl": 8.0, "alp-gmm": -1.0}, {}, seed=2)
    table = replication(first, same)
    assert len(table.splitlines()) == 2 + 2 * len(PRIMARY)
    v = _verdicts(table)
    assert v[("final_target_return", "spdl - random")] == "replicated"
    assert v[("final_target_return", "alp-gmm - random")] == "replicated"
    assert v[("solved", "spdl - alp-gmm")] == "replicated"
    assert v[("solved", "spalp - alp-gmm")] == "not significant in either"
    v = _verdicts(replication(first, other))
    # alp-gmm above random in the first set, below it in the other: the direction differs.
    assert v[("final_target_return", "alp-gmm - random")] == "**not replicated**"
    assert v[("solved", "spdl - random")] == "**not replicated**"  # 20/20 vs 0/20, then 0 vs 0
    assert "0/20 vs 0/20" in replication(first, other)
