"""Bootstrap intervals, Welch tests and Holm's correction for comparing teachers."""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
import pytest
from scipy import stats

from spalp.experiments.stats import (
    compare,
    compare_family,
    holm,
    max_group_p,
    permutation_p,
    share_at,
)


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


def _brute_force_p(a, b):
    """Every ordering of the pooled values (not only the distinct splits), exact arithmetic."""
    pooled, k = [Fraction(v) for v in (*a, *b)], len(a)

    def diff(xs):
        return abs(sum(xs[:k]) / k - sum(xs[k:]) / (len(xs) - k))

    observed = diff(pooled)
    orders = list(itertools.permutations(pooled))
    return Fraction(sum(diff(o) >= observed for o in orders), len(orders))


@pytest.mark.parametrize(
    ("a", "b"),
    [
        ([100, 100, 100, 96], [100, 100, 100]),  # most values tie at 100
        ([100, 99, 98], [100, 100, 100, 100]),
        ([1, 2, 3], [4, 5, 6, 7]),  # the most extreme split and its mirror: p = 2 / 35
        ([5, 5], [5, 5, 5]),  # all equal: p = 1
        ([3], [1, 2, 3, 4, 5]),
    ],
)
def test_permutation_p_is_the_exact_enumeration(a, b):
    assert permutation_p(a, b) == pytest.approx(float(_brute_force_p(a, b)), abs=1e-12)
    assert permutation_p(b, a) == pytest.approx(permutation_p(a, b), abs=1e-12)


def test_permutation_p_matches_scipy_exact_for_equal_sizes():
    def mean_difference(x, y, axis=-1):
        return np.mean(x, axis=axis) - np.mean(y, axis=axis)

    rng = np.random.default_rng(2)
    for a, b in [([100.0] * 4 + [99.2, 98.4], [100.0] * 5 + [99.6]),
                 (rng.normal(0, 1, 6), rng.normal(1, 1, 6))]:  # fmt: skip
        ref = stats.permutation_test((a, b), mean_difference, permutation_type="independent",
                                     n_resamples=np.inf, vectorized=True).pvalue  # fmt: skip
        assert permutation_p(a, b) == pytest.approx(ref, abs=1e-12)
    # 10 vs 10, 3 lower values all on one side: C(17, 7) splits put all 3 in a, as many in b
    a = [100.0] * 7 + [99.2, 98.4, 99.2]
    b = [100.0] * 10
    assert permutation_p(a, b) == pytest.approx(2 * math.comb(17, 7) / math.comb(20, 10))


def test_permutation_p_refuses_what_it_cannot_enumerate():
    with pytest.raises(ValueError, match="non-empty"):
        permutation_p([], [1.0])
    with pytest.raises(ValueError, match="finite"):
        permutation_p([1.0, math.inf], [1.0])
    with pytest.raises(ValueError, match=r"184756 splits, more than max_splits=1000"):
        permutation_p(range(10), range(10), max_splits=1000)
    for bad in (0, True, 2.5):
        with pytest.raises(ValueError, match="max_splits must be a positive integer"):
            permutation_p([1.0], [2.0], max_splits=bad)


def test_share_at_counts_runs_at_the_level():
    assert share_at([100.0, 99.2, 100.0]) == (2, 3)
    assert share_at([50.0], level=50.0) == (1, 1)
    assert share_at([]) == (0, 0)


@pytest.mark.parametrize(
    ("sizes", "hits", "at_least"),
    [([5] * 6, 2, 2), ([3, 2, 4], 3, 2), ([3, 2, 4], 4, 3), ([2, 2], 1, 1), ([4, 1], 3, 3)],
)
def test_max_group_p_counts_every_placement(sizes, hits, at_least):
    group = [g for g, n in enumerate(sizes) for _ in range(n)]
    placements = list(itertools.combinations(range(len(group)), hits))
    some = sum(max(np.bincount([group[i] for i in c], minlength=len(sizes)), default=0) >= at_least
               for c in placements)  # fmt: skip
    assert max_group_p(sizes, hits, at_least) == pytest.approx(some / len(placements), abs=1e-15)


def test_max_group_p_of_the_point_mass_look():
    # 6 teachers x 5 seeds, both solving runs on one teacher: picked after looking, 0.138; the
    # teacher named in advance would have C(5, 2) / C(30, 2) = 0.023 (Fisher's exact test).
    assert max_group_p([5] * 6, 2, 2) == pytest.approx(6 * math.comb(5, 2) / math.comb(30, 2))
    assert f"{max_group_p([5] * 6, 2, 2):.3f}" == "0.138"
    assert max_group_p([5] * 6, 2, 3) == 0.0 and max_group_p([5] * 6, 0, 0) == 1.0
    for sizes, hits, at_least in (([], 1, 1), ([0], 0, 1), ([2], 3, 1), ([2], 1.0, 1),
                                  ([2], 1, True)):  # fmt: skip
        with pytest.raises(ValueError, match="max_group_p"):
            max_group_p(sizes, hits, at_least)


def test_equivalence_is_two_one_sided_welch_tests():
    from scipy import stats

    from spalp.experiments.stats import equivalence

    rng = np.random.default_rng(3)
    a, b = rng.normal(0.2, 0.4, 10), rng.normal(0.0, 0.6, 12)
    eq = equivalence(a, b, margin=0.5)
    lower = stats.ttest_ind(a + 0.5, b, equal_var=False, alternative="greater").pvalue
    upper = stats.ttest_ind(a - 0.5, b, equal_var=False, alternative="less").pvalue
    assert eq.p == pytest.approx(max(lower, upper), rel=1e-12)
    assert eq.difference == pytest.approx(a.mean() - b.mean())
    # the 90 % interval lies inside the margin exactly when the test rejects at 5 %
    assert (eq.p < 0.05) == (-0.5 < eq.low and eq.high < 0.5)
    far = equivalence(a + 2.0, b, margin=0.5)
    assert far.p > 0.5 and far.low > 0.5


@pytest.mark.parametrize(("kwargs", "message"), [({"margin": 0}, "margin"),
                                                 ({"margin": 1, "alpha": 0.6}, "alpha")])
def test_equivalence_refuses_bad_settings(kwargs, message):
    from spalp.experiments.stats import equivalence

    with pytest.raises(ValueError, match=message):
        equivalence([1.0, 2.0], [1.0, 3.0], **kwargs)


def test_mean_interval_is_scipys_bca_and_degenerate_samples_give_the_mean():
    from scipy import stats as sps

    from spalp.experiments.stats import mean_interval

    v = [1.0, 2.5, 2.0, 7.0, 3.5, 0.5]
    res = sps.bootstrap((np.array(v),), np.mean, n_resamples=10_000, method="BCa",
                        random_state=np.random.default_rng(0))  # fmt: skip
    assert mean_interval(v) == (res.confidence_interval.low, res.confidence_interval.high)
    assert mean_interval([4.0, 4.0, 4.0]) == (4.0, 4.0)
    assert mean_interval([2.0]) == (2.0, 2.0)
    low, high = mean_interval(v, seed=1)
    assert low < np.mean(v) < high
