"""Comparing teachers honestly: bootstrap intervals of differences, Welch tests, Holm's correction.

For two groups of per-seed results (e.g. final % mastered of SPALP and of ALP-GMM on held-out
seeds), :func:`compare` gives the difference of means, its 95 % bootstrap interval
(:func:`scipy.stats.bootstrap`, BCa, resampling each group independently), and Welch's t-test
p-value; :func:`holm` corrects a family of p-values (Holm-Bonferroni, controlling the family-wise
error rate), and :func:`compare_family` does both for many comparisons at once.

For groups where most values tie (e.g. most seeds at 100 % mastered), a bootstrap interval depends
on which resamples happen to hold the few other values; :func:`permutation_p` gives the exact
permutation test of the difference of means instead (every split of the pooled values, no
randomness), and :func:`share_at` the share of runs that reach a value (such as 100 %).

A look chosen after seeing the data ("both solving runs are SPDL's") needs the selection in its
p-value: :func:`max_group_p` is the chance that *some* group holds that many of the successes.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from spalp.schema import check_int

__all__ = [
    "Comparison",
    "Equivalence",
    "compare",
    "compare_family",
    "equivalence",
    "holm",
    "max_group_p",
    "mean_interval",
    "mostly_tied",
    "permutation_p",
    "quiet_precision_loss",
    "share_at",
]


@dataclass(frozen=True)
class Comparison:
    """``a`` against ``b``: mean difference ``a - b`` with its interval and tests.

    Attributes
    ----------
    n_a, n_b: group sizes (seeds).
    difference: mean(a) - mean(b).
    low, high: the bootstrap confidence interval of the difference (NaN when undefined).
    p: Welch's two-sided t-test p-value (NaN for fewer than 2 values per group).
    p_holm: ``p`` after Holm's correction over its family (``p`` itself when alone).
    """

    n_a: int
    n_b: int
    difference: float
    low: float
    high: float
    p: float
    p_holm: float

    @property
    def significant(self) -> bool:
        """Whether the corrected p-value is below 0.05."""
        return self.p_holm < 0.05


def _interval(
    a: np.ndarray, b: np.ndarray, confidence: float, n_resamples: int, seed: int
) -> tuple[float, float]:
    from scipy import stats

    if a.size < 2 or b.size < 2:
        return math.nan, math.nan
    if np.ptp(a) == 0 and np.ptp(b) == 0:  # no spread: the interval is the point itself
        d = float(a.mean() - b.mean())
        return d, d
    def run(method: str) -> tuple[float, float]:
        # Where BCa is undefined (degenerate resamples) scipy warns and returns NaN: the
        # percentile fallback below handles it, and the warnings would land in a table.
        with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", stats.DegenerateDataWarning)
            return _bootstrap(method)

    def _bootstrap(method: str) -> tuple[float, float]:
        res = stats.bootstrap(
            (a, b), lambda x, y, axis=-1: np.mean(x, axis=axis) - np.mean(y, axis=axis),
            confidence_level=confidence, n_resamples=n_resamples, method=method,
            rng=np.random.default_rng(seed), vectorized=True,
        )  # fmt: skip
        return res.confidence_interval

    low, high = run("BCa")
    if not (math.isfinite(low) and math.isfinite(high)):  # BCa undefined: fall back
        low, high = run("percentile")
    return float(low), float(high)


def _groups(a: Sequence[float], b: Sequence[float], what: str) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if x.ndim != 1 or y.ndim != 1 or not x.size or not y.size:
        raise ValueError(f"{what} needs two non-empty 1-D groups of values")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError(f"{what} needs finite values")
    return x, y


@contextmanager
def quiet_precision_loss() -> Iterator[None]:
    """Silence scipy's "Precision loss occurred in moment calculation" ``RuntimeWarning``:
    per-seed results that are nearly identical (most seeds at 100 % mastered) are an answer
    here, not a fault, and the warning would land in the middle of a printed table."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Precision loss occurred", RuntimeWarning)
        yield


def compare(
    a: Sequence[float],
    b: Sequence[float],
    *,
    confidence: float = 0.95,
    n_resamples: int = 10_000,
    seed: int = 0,
) -> Comparison:
    """Compare per-seed results ``a`` and ``b`` (see :class:`Comparison`); ``seed`` fixes the
    bootstrap's resampling, so the same inputs give the same interval."""
    from scipy import stats

    x, y = _groups(a, b, "compare")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    with quiet_precision_loss():
        low, high = _interval(x, y, confidence, n_resamples, seed)
    p = math.nan
    if x.size >= 2 and y.size >= 2:
        if np.ptp(x) == 0 and np.ptp(y) == 0:
            p = 1.0 if x[0] == y[0] else 0.0
        else:
            with quiet_precision_loss():
                p = float(stats.ttest_ind(x, y, equal_var=False).pvalue)
    d = float(x.mean() - y.mean())
    return Comparison(int(x.size), int(y.size), d, low, high, p, p)


def mean_interval(values: Sequence[float], *, n_resamples: int = 10_000, seed: int = 0
                  ) -> tuple[float, float]:
    """95 % BCa bootstrap interval ``(low, high)`` of the mean of one sample (``seed`` fixes the
    resampling); a sample of one value, or of equal values, gives ``(mean, mean)``."""
    from scipy import stats

    v = np.asarray(values, dtype=np.float64)
    if v.size < 2 or np.ptp(v) == 0:
        return float(v.mean()), float(v.mean())
    with quiet_precision_loss():
        res = stats.bootstrap((v,), np.mean, n_resamples=n_resamples, method="BCa",
                              random_state=np.random.default_rng(seed))  # fmt: skip
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values, in the input order (NaN stays NaN, not counted)."""
    p = np.asarray(p_values, dtype=np.float64)
    valid = np.flatnonzero(~np.isnan(p))
    out = np.full(p.shape, math.nan)
    m = valid.size
    running = 0.0
    for rank, i in enumerate(valid[np.argsort(p[valid], kind="stable")]):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out.tolist()


def compare_family(
    pairs: Mapping[str, tuple[Sequence[float], Sequence[float]]], **options: float
) -> dict[str, Comparison]:
    """:func:`compare` each ``name -> (a, b)``, then correct the family's p-values with Holm."""
    results = {name: compare(a, b, **options) for name, (a, b) in pairs.items()}
    corrected = holm([c.p for c in results.values()])
    return {
        name: Comparison(c.n_a, c.n_b, c.difference, c.low, c.high, c.p, q)
        for (name, c), q in zip(results.items(), corrected, strict=True)
    }


#: The most splits :func:`permutation_p` enumerates by default (10 + 10 seeds: 184 756).
MAX_SPLITS = 2_000_000


def permutation_p(a: Sequence[float], b: Sequence[float], *, max_splits: int = MAX_SPLITS) -> float:
    """Exact two-sided permutation test of ``mean(a) - mean(b)``: the share of all
    ``C(n_a + n_b, n_a)`` ways of splitting the pooled values into groups of ``n_a`` and ``n_b``
    whose difference of means is at least as far from 0 as the observed one (ties count, with a
    tolerance of 1e-9 times the pooled values' absolute sum for rounding). Every split is
    enumerated, so there is no randomness; with equal group sizes the null distribution is
    symmetric and this equals
    ``scipy.stats.permutation_test(..., permutation_type="independent", n_resamples=np.inf)``
    (which enumerates exactly once ``n_resamples`` reaches the number of splits).

    ``ValueError`` for an empty or non-finite group, or more than ``max_splits`` splits.
    """
    x, y = _groups(a, b, "permutation_p")
    max_splits = check_int("permutation_p: max_splits", max_splits)
    pooled = np.concatenate([x, y])
    n, k = pooled.size, x.size
    splits = math.comb(n, k)
    if splits > max_splits:
        raise ValueError(
            f"permutation_p: {k} + {y.size} values have {splits} splits, more than "
            f"max_splits={max_splits}; pass a larger max_splits or use a sampled test"
        )
    # mean(a) - mean(b) is increasing in sum(a) (the pooled total is fixed): compare sums, each
    # centred on the sum a group of k would have under equal means.
    centre = pooled.sum() * k / n
    observed = abs(x.sum() - centre)
    tolerance = 1e-9 * float(np.abs(pooled).sum())
    extreme = 0
    combos = itertools.combinations(range(n), k)
    while True:
        chunk = np.fromiter(itertools.islice(combos, 65_536), dtype=np.dtype((np.intp, k)))
        if not chunk.size:
            break
        sums = pooled[chunk].sum(axis=1)
        extreme += int(np.count_nonzero(np.abs(sums - centre) >= observed - tolerance))
    return extreme / splits


def mostly_tied(a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether one value holds more than half of the pooled ``a`` and ``b``, not all of them
    (e.g. most seeds at 100 %): where a bootstrap interval hangs on the few other values."""
    _, counts = np.unique(np.concatenate([np.asarray(a, float), np.asarray(b, float)]),
                          return_counts=True)  # fmt: skip
    return len(counts) > 1 and 2 * counts.max() > counts.sum()


def share_at(values: Sequence[float], level: float = 100.0) -> tuple[int, int]:
    """``(how many of values equal level, how many values)``, e.g. runs at 100 % mastered."""
    v = np.asarray(values, dtype=np.float64)
    return int(np.count_nonzero(np.isclose(v, level, rtol=0.0, atol=1e-9))), int(v.size)


def max_group_p(sizes: Sequence[int], hits: int, at_least: int) -> float:
    """The chance that some group holds at least ``at_least`` of ``hits`` successes when the
    successes fall on the ``sum(sizes)`` runs at random (every set of ``hits`` runs equally
    likely: no group effect), for groups of ``sizes`` runs.

    The p-value of "one group has ``at_least`` of the successes" when that group was picked
    after looking at the data: e.g. 6 teachers x 5 seeds, 2 solving runs both on one teacher:
    ``6 * C(5, 2) / C(30, 2) = 0.138``, against ``C(5, 2) / C(30, 2) = 0.023`` (Fisher's exact
    test) for a teacher named in advance. Exact (integer counts): the placements in which every
    group holds fewer than ``at_least`` are counted as the coefficient of ``x**hits`` in
    ``prod_g sum_{j < at_least} C(n_g, j) x**j``.
    """
    hits = check_int("max_group_p: hits", hits, ge=0)
    at_least = check_int("max_group_p: at_least", at_least, ge=0)
    groups = [check_int(f"max_group_p: sizes[{i}]", n) for i, n in enumerate(sizes)]
    if not groups:
        raise ValueError(f"max_group_p: sizes must hold at least one group, got {sizes!r}")
    total = sum(groups)
    if hits > total:
        raise ValueError(f"max_group_p: hits={hits} is more than the {total} runs")
    if at_least == 0:
        return 1.0
    below = [1]  # below[j]: placements of j successes with every group under at_least so far
    for n in groups:
        ways = [math.comb(n, j) for j in range(min(at_least - 1, n) + 1)]
        below = [sum(below[j - i] * w for i, w in enumerate(ways) if 0 <= j - i < len(below))
                 for j in range(len(below) + len(ways) - 1)]  # fmt: skip
    fewer = below[hits] if hits < len(below) else 0
    placements = math.comb(total, hits)
    return (placements - fewer) / placements


@dataclass(frozen=True)
class Equivalence:
    """Two one-sided Welch tests (TOST) of ``|mean(a) - mean(b)| < margin``.

    ``difference``: mean(a) - mean(b); ``low``, ``high``: its ``1 - 2 alpha`` Welch interval (the
    90 % interval for a test at 5 %); ``p``: the larger of the two one-sided p-values (equivalence
    is shown at level alpha when ``p < alpha``, i.e. when the interval lies inside the margin).
    """

    difference: float
    low: float
    high: float
    p: float
    margin: float


def equivalence(
    a: Sequence[float], b: Sequence[float], *, margin: float, alpha: float = 0.05
) -> Equivalence:
    """TOST of ``a`` against ``b`` within ``+-margin`` (Welch's standard error and degrees of
    freedom, as ``scipy.stats.ttest_ind(equal_var=False)``)."""
    from scipy import stats

    x, y = _groups(a, b, "equivalence")
    if x.size < 2 or y.size < 2:
        raise ValueError("equivalence needs at least 2 values per group")
    if not margin > 0 or not 0 < alpha < 0.5:
        raise ValueError(f"equivalence needs margin > 0 and 0 < alpha < 0.5, got {margin}, {alpha}")
    va, vb = x.var(ddof=1) / x.size, y.var(ddof=1) / y.size
    se = math.sqrt(va + vb)
    d = float(x.mean() - y.mean())
    if se == 0:
        inside = abs(d) < margin
        return Equivalence(d, d, d, 0.0 if inside else 1.0, margin)
    df = (va + vb) ** 2 / (va**2 / (x.size - 1) + vb**2 / (y.size - 1))
    p_low = float(stats.t.sf((d + margin) / se, df))  # H0: d <= -margin
    p_high = float(stats.t.cdf((d - margin) / se, df))  # H0: d >= margin
    half = float(stats.t.ppf(1 - alpha, df)) * se
    return Equivalence(d, d - half, d + half, max(p_low, p_high), margin)
