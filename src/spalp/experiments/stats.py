"""Comparing teachers honestly: bootstrap intervals of differences, Welch tests, Holm's correction.

For two groups of per-seed results (e.g. final % mastered of SPALP and of ALP-GMM on held-out
seeds), :func:`compare` gives the difference of means, its 95 % bootstrap interval
(:func:`scipy.stats.bootstrap`, BCa, resampling each group independently), and Welch's t-test
p-value; :func:`holm` corrects a family of p-values (Holm-Bonferroni, controlling the family-wise
error rate), and :func:`compare_family` does both for many comparisons at once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Comparison", "compare", "compare_family", "holm"]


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

    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if x.ndim != 1 or y.ndim != 1 or not x.size or not y.size:
        raise ValueError("compare needs two non-empty 1-D groups of values")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("compare needs finite values")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    low, high = _interval(x, y, confidence, n_resamples, seed)
    p = math.nan
    if x.size >= 2 and y.size >= 2:
        if np.ptp(x) == 0 and np.ptp(y) == 0:
            p = 1.0 if x[0] == y[0] else 0.0
        else:
            p = float(stats.ttest_ind(x, y, equal_var=False).pvalue)
    d = float(x.mean() - y.mean())
    return Comparison(int(x.size), int(y.size), d, low, high, p, p)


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
