"""Bootstrap intervals, Welch tests and Holm's correction for comparing teachers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from spalp.experiments.stats import compare, compare_family, holm


def test_holm_matches_the_textbook_procedure():
    p = [0.01, 0.04, 0.03, 0.005]
    # sorted: 0.005*4=0.02, 0.01*3=0.03, 0.03*2=0.06, 0.04*1=0.04 -> running max 0.06
    assert holm(p) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5]) == [0.5]
    assert holm([0.9, 0.8]) == [1.0, 1.0]  # capped at 1
    out = holm([0.01, math.nan, 0.02])
    assert out[0] == pytest.approx(0.02) and math.isnan(out[1]) and out[2] == pytest.approx(0.02)


def test_compare_difference_interval_and_welch():
    rng = np.random.default_rng(0)
    a, b = rng.normal(60, 5, 10), rng.normal(50, 5, 10)
    c = compare(a, b, n_resamples=2000)
    assert c.difference == pytest.approx(a.mean() - b.mean())
    assert c.low < c.difference < c.high and c.low > 0  # a clear difference
    assert c.p == pytest.approx(stats.ttest_ind(a, b, equal_var=False).pvalue)
    assert compare(a, b, n_resamples=2000) == c  # same seed, same interval
    same = compare(a, a + rng.normal(0, 0.01, 10), n_resamples=2000)
    assert same.low < 0 < same.high and not same.significant


def test_compare_degenerate_groups():
    c = compare([70.0] * 5, [70.0] * 5)
    assert (c.difference, c.low, c.high, c.p) == (0.0, 0.0, 0.0, 1.0)
    one = compare([1.0], [2.0])
    assert one.difference == -1.0 and math.isnan(one.low) and math.isnan(one.p)
    with pytest.raises(ValueError, match="non-empty"):
        compare([], [1.0])
    with pytest.raises(ValueError, match="finite"):
        compare([1.0, math.nan], [1.0, 2.0])


def test_family_is_holm_corrected():
    rng = np.random.default_rng(1)
    pairs = {f"row{i}": (rng.normal(0, 1, 8), rng.normal(0, 1, 8)) for i in range(5)}
    fam = compare_family(pairs, n_resamples=1000)
    raw = [c.p for c in fam.values()]
    assert [c.p_holm for c in fam.values()] == pytest.approx(holm(raw))
    assert all(c.p_holm >= c.p for c in fam.values())
