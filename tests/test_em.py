"""Tests of the batched EM (spalp.teachers._em) against scikit-learn's GaussianMixture."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from spalp.teachers import _em
from spalp.teachers._em import GMMFit, fit_gmm_candidates

KS = list(range(2, 11))
EPS10 = 10 * np.finfo(np.float64).eps


def alp_like(rng: np.random.Generator, n: int, d: int, clustered: bool) -> np.ndarray:
    """``(n, d + 1)`` rows ``[task in [0, 1]^d, ALP]``: ALP mostly near 0, a few high blobs."""
    if clustered:
        centres = rng.random((3, d))
        tasks = np.clip(centres[rng.integers(3, size=n)] + rng.normal(0, 0.07, (n, d)), 0, 1)
    else:
        tasks = rng.random((n, d))
    alp = np.abs(rng.normal(0.0, 0.03, n))
    for centre in rng.random((2, d)):
        near = np.linalg.norm(tasks - centre, axis=1) < 0.25
        alp[near] = rng.uniform(0.3, 0.8) + rng.normal(0.0, 0.08, int(near.sum()))
    return np.column_stack([tasks, np.clip(alp, 0.0, 1.0)])


def ten_blobs(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """ALP-like rows from 10 tight Gaussian blobs (sd 0.01), each with its own ALP level.

    The blobs are so far apart that k = 10 is the clear lowest-AIC choice (fewer components must
    merge blobs at a large likelihood cost); only the fits with k < 10 have several optima.
    """
    centres = rng.uniform(0.1, 0.9, (10, d))
    levels = np.linspace(0.05, 0.95, 10)[rng.permutation(10)]
    blob = np.arange(n) % 10
    return np.column_stack(
        [centres[blob] + rng.normal(0, 0.01, (n, d)), levels[blob] + rng.normal(0, 0.01, n)]
    )


def sklearn_gmm(X: np.ndarray, k: int, seed: int, **init) -> GaussianMixture:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return GaussianMixture(
            n_components=k, covariance_type="full", n_init=1, max_iter=100, tol=1e-3,
            reg_covar=1e-6, init_params="kmeans", random_state=seed, **init,
        ).fit(X)


def sklearn_from_labels(X: np.ndarray, k: int, labels: np.ndarray) -> GaussianMixture:
    """scikit-learn's EM started where ours starts: the M step of hard k-means ``labels``."""
    resp = np.eye(k)[labels]
    nk = resp.sum(axis=0) + EPS10
    means = resp.T @ X / nk[:, None]
    cov = np.stack([(resp[:, j, None] * (X - means[j])).T @ (X - means[j]) / nk[j]
                    for j in range(k)]) + 1e-6 * np.eye(X.shape[1])
    return sklearn_gmm(X, k, 0, weights_init=nk / nk.sum(), means_init=means,
                       precisions_init=np.linalg.inv(cov))


def n_params(k: int, dim: int) -> int:
    return k * dim + k * dim * (dim + 1) // 2 + k - 1


def aic(log_likelihood: float, k: int, dim: int) -> float:
    return -2.0 * log_likelihood + 2.0 * n_params(k, dim)


# --- same initialisation: the EM itself must match scikit-learn's to rounding -------------------


@pytest.mark.parametrize(("d", "clustered"), [(2, False), (3, True)])
def test_em_matches_sklearn_from_same_init(d: int, clustered: bool) -> None:
    X = alp_like(np.random.default_rng(10 + d), 250, d, clustered)
    rngs = _em._candidate_rngs(7, KS)
    init = [_em._kmeans_pp(X, k, r) for k, r in zip(KS, rngs, strict=True)]
    labels = _em._kmeans_labels(X, init)
    ours = _em._fit(X, init, max_iter=100, tol=1e-3, reg_covar=1e-6)
    for c, (k, fit) in enumerate(zip(KS, ours, strict=True)):
        gm = sklearn_from_labels(X, k, labels[:, c])
        assert fit.n_iter == gm.n_iter_
        assert fit.converged == gm.converged_
        assert fit.log_likelihood == pytest.approx(gm.score(X) * len(X), rel=1e-7, abs=1e-7)
        np.testing.assert_allclose(fit.weights, gm.weights_, atol=1e-7)
        np.testing.assert_allclose(fit.means, gm.means_, atol=1e-6)
        np.testing.assert_allclose(fit.covariances, gm.covariances_, atol=1e-6)


def sklearn_from_our_init(X: np.ndarray, seed: int) -> tuple[list[float], list[float]]:
    """(our log-likelihoods, scikit-learn's) for every k in KS, scikit-learn's EM started from
    the responsibilities of our k-means initialisation."""
    rngs = _em._candidate_rngs(seed, KS)
    labels = _em._kmeans_labels(X, [_em._kmeans_pp(X, k, r) for k, r in zip(KS, rngs, strict=True)])
    ours = [f.log_likelihood for f in fit_gmm_candidates(X, KS, seed=seed)]
    theirs = [sklearn_from_labels(X, k, labels[:, c]).score(X) * len(X) for c, k in enumerate(KS)]
    return ours, theirs


@pytest.mark.parametrize("i", range(8))
def test_same_k_and_likelihood_within_1_percent_on_alp_like_data(i: int) -> None:
    # The check, on the same data and the same k-means initialisations: the model
    # selection over k = 2..10 picks the same k, and every candidate's log-likelihood is within 1 %.
    d = 2 + i % 2
    X = alp_like(np.random.default_rng([30, i]), 250, d, clustered=i % 4 >= 2)
    ours, theirs = sklearn_from_our_init(X, seed=i)
    assert best_k(ours, d + 1) == best_k(theirs, d + 1)
    np.testing.assert_allclose(ours, theirs, rtol=0.01)


@pytest.mark.parametrize("k", [3, 8])
def test_lloyd_matches_sklearn_kmeans_from_same_centres(k: int) -> None:
    X = alp_like(np.random.default_rng(3), 250, 2, clustered=False)
    init = _em._kmeans_pp(X, k, np.random.default_rng(5))
    ours = _em._kmeans_labels(X, [init])[:, 0]
    km = KMeans(n_clusters=k, init=init, n_init=1, algorithm="lloyd").fit(X)
    np.testing.assert_array_equal(ours, km.labels_)


def test_kmeans_pp_picks_distinct_rows() -> None:
    X = np.random.default_rng(0).random((250, 3))
    centres = _em._kmeans_pp(X, 10, np.random.default_rng(1))
    rows = [int(np.flatnonzero((X == c).all(axis=1))[0]) for c in centres]
    assert len(set(rows)) == 10


# --- independent seeds: model selection and likelihoods must agree -------------------------------


def best_k(log_likelihoods: list[float], dim: int) -> int:
    return KS[int(np.argmin([aic(ll, k, dim) for k, ll in zip(KS, log_likelihoods, strict=True)]))]


def sklearn_lls(X: np.ndarray, seed: int) -> list[float]:
    return [sklearn_gmm(X, k, seed).score(X) * len(X) for k in KS]


@pytest.mark.parametrize(("d", "data_seed"), [(2, 0), (2, 1), (3, 0), (3, 1)])
def test_selected_k_matches_sklearn_on_separated_blobs(d: int, data_seed: int) -> None:
    X = ten_blobs(np.random.default_rng([d, data_seed]), 250, d)
    ours = [f.log_likelihood for f in fit_gmm_candidates(X, KS, seed=data_seed)]
    theirs = sklearn_lls(X, data_seed)
    k = best_k(ours, d + 1)
    assert k == best_k(theirs, d + 1) == 10
    # Smaller k land in different (legitimate) optima: which blobs merge depends on the init.
    assert abs(ours[KS.index(k)] - theirs[KS.index(k)]) <= 0.01 * abs(theirs[KS.index(k)])


def test_as_close_to_sklearn_as_sklearn_with_another_seed() -> None:
    """On ALP-like data the lowest-AIC k depends on the k-means seed even within scikit-learn
    (many near-equal optima at large k). Our random streams differ from scikit-learn's, so we
    require ours to agree with scikit-learn (seed s) about as well as scikit-learn with seed
    s + 1000 does, and to have no systematic likelihood bias. 12 data sets, none skipped.
    """
    agree_ours = agree_sk = 0
    rel_ours, rel_sk, close_ours, close_sk = [], [], [], []
    for i in range(12):
        d = 2 + i % 2
        X = alp_like(np.random.default_rng([20, i]), 250, d, clustered=i % 4 >= 2)
        ref = np.asarray(sklearn_lls(X, i))
        other = np.asarray(sklearn_lls(X, i + 1000))
        ours = np.asarray([f.log_likelihood for f in fit_gmm_candidates(X, KS, seed=i)])
        agree_ours += best_k(list(ours), d + 1) == best_k(list(ref), d + 1)
        agree_sk += best_k(list(other), d + 1) == best_k(list(ref), d + 1)
        rel_ours.append((ours - ref) / np.abs(ref))
        rel_sk.append((other - ref) / np.abs(ref))
        close_ours.append(np.abs(ours - ref) <= 0.01 * np.abs(ref))
        close_sk.append(np.abs(other - ref) <= 0.01 * np.abs(ref))
    assert agree_ours >= agree_sk - 2, (agree_ours, agree_sk)
    assert abs(np.mean(rel_ours)) <= 0.01, np.mean(rel_ours)
    assert np.mean(close_ours) >= np.mean(close_sk) - 0.15, (np.mean(close_ours), np.mean(close_sk))


# --- contract: shapes, determinism, arguments, degenerate data ------------------------------


def test_shapes_and_fields() -> None:
    X = alp_like(np.random.default_rng(1), 250, 3, clustered=True)
    fits = fit_gmm_candidates(X, KS, seed=0)
    assert [f.k for f in fits] == KS
    for f in fits:
        assert isinstance(f, GMMFit)
        assert f.weights.shape == (f.k,)
        assert f.means.shape == (f.k, 4)
        assert f.covariances.shape == (f.k, 4, 4)
        assert f.weights.sum() == pytest.approx(1.0)
        assert isinstance(f.log_likelihood, float) and np.isfinite(f.log_likelihood)
        assert 1 <= f.n_iter <= 100 and isinstance(f.converged, bool)
        np.testing.assert_allclose(f.covariances, np.swapaxes(f.covariances, 1, 2))
        assert np.all(np.linalg.eigvalsh(f.covariances) > 0)
        assert f.n_parameters == n_params(f.k, 4)
        assert f.aic == pytest.approx(aic(f.log_likelihood, f.k, 4))
        with pytest.raises(ValueError):
            f.means[0, 0] = 1.0  # read-only


def test_deterministic_and_independent_of_other_ks() -> None:
    X = alp_like(np.random.default_rng(2), 250, 2, clustered=False)
    a = fit_gmm_candidates(X, KS, seed=3)
    b = fit_gmm_candidates(X.copy(), KS, seed=3)
    alone = fit_gmm_candidates(X, [10, 5], seed=3)
    for f, g in zip(a, b, strict=True):
        for name in ("weights", "means", "covariances"):
            assert np.array_equal(getattr(f, name), getattr(g, name))
        assert (f.log_likelihood, f.n_iter, f.converged) == (g.log_likelihood, g.n_iter,
                                                            g.converged)
    assert [f.k for f in alone] == [10, 5]
    # Candidates draw from their own streams, so a fit does not depend on the other ks.
    assert np.allclose(alone[0].means, a[8].means) and np.allclose(alone[1].means, a[3].means)
    other = fit_gmm_candidates(X, KS, seed=4)
    assert any(not np.array_equal(f.means, g.means) for f, g in zip(a, other, strict=True))


def test_k_larger_than_n_is_skipped() -> None:
    X = np.random.default_rng(0).random((5, 3))
    fits = fit_gmm_candidates(X, range(2, 11), seed=0)
    assert [f.k for f in fits] == [2, 3, 4, 5]
    assert fit_gmm_candidates(X[:1], [2, 3], seed=0) == []
    (single,) = fit_gmm_candidates(X[:1], [1, 2], seed=0)
    assert single.k == 1 and np.isfinite(single.log_likelihood)


def test_all_rows_equal_is_finite() -> None:
    X = np.tile([0.2, 0.7, 0.0], (250, 1))
    for f in fit_gmm_candidates(X, KS, seed=0):
        assert np.isfinite(f.log_likelihood)
        assert np.all(np.isfinite(f.means)) and np.all(np.isfinite(f.covariances))
        assert np.all(np.isfinite(f.weights)) and f.weights.sum() == pytest.approx(1.0)


def test_constant_column_and_duplicates_are_finite() -> None:
    rng = np.random.default_rng(4)
    X = np.column_stack([rng.random(250), np.full(250, 0.5), np.zeros(250)])
    X[100:] = X[:150]  # many duplicated rows
    fits = fit_gmm_candidates(X, KS, seed=1)
    assert all(np.isfinite(f.log_likelihood) for f in fits)
    for f in fits:
        # reg_covar keeps the constant dimensions' variance at (about) 1e-6.
        assert np.all(f.covariances[:, 1, 1] == pytest.approx(1e-6, rel=1e-3))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"X": np.zeros(5)}, "2-D"),
        ({"X": np.full((5, 2), np.nan)}, "finite"),
        ({"ks": [0, 2]}, "k in ks"),
        ({"ks": [2, 2]}, "repeat"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"max_iter": 0}, "max_iter"),
        ({"tol": -1.0}, "tol"),
        ({"reg_covar": float("nan")}, "reg_covar"),
    ],
)
def test_bad_arguments(kwargs: dict, match: str) -> None:
    args = {"X": np.random.default_rng(0).random((20, 2)), "ks": [2, 3], "seed": 0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        fit_gmm_candidates(args.pop("X"), args.pop("ks"), **args)


def test_far_offset_data_with_zero_reg_covar() -> None:
    # Large offsets break the one-pass covariance formula; the centred fallback must take over.
    rng = np.random.default_rng(6)
    X = 1e6 + alp_like(rng, 250, 2, clustered=True)
    X[:30] = X[0]  # a duplicated block gives (near) zero variance with reg_covar = 0
    fits = fit_gmm_candidates(X, [2, 3, 4], seed=0, reg_covar=1e-9)
    ref = fit_gmm_candidates(X - 1e6, [2, 3, 4], seed=0, reg_covar=1e-9)
    for f, g in zip(fits, ref, strict=True):
        assert np.isfinite(f.log_likelihood)
        assert f.log_likelihood == pytest.approx(g.log_likelihood, rel=1e-3)
