"""Fitting the candidate Gaussian mixtures of ALP-GMM and picking one by an information criterion.

Two interchangeable backends fit the candidates:

- ``"sklearn"``: scikit-learn's ``GaussianMixture``, one model per candidate k (the reference).
- ``"numpy"``: :func:`spalp.teachers._em.fit_gmm_candidates`, all candidates batched in one EM
  loop, several times faster; ``tests/test_em.py`` checks it against scikit-learn.

Both run with BLAS/OpenMP limited to one thread: on small data threading only costs time.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from spalp.teachers._checks import mixture_problem

__all__ = [
    "BACKENDS",
    "COVARIANCE_TYPES",
    "CRITERIA",
    "Mixture",
    "criterion_value",
    "fit_best_mixture",
    "n_parameters",
]

CRITERIA = ("aic", "bic", "aicc")
BACKENDS = ("numpy", "sklearn")
COVARIANCE_TYPES = ("full", "diag", "spherical", "tied")


@dataclass(frozen=True)
class Mixture:
    """A fitted Gaussian mixture over rows ``[task..., ALP]`` (``D = d + 1`` columns).

    Attributes
    ----------
    weights: (k,) mixture weights.
    means: (k, D) component means; the last column is the component's mean ALP.
    covariances: (k, D, D) full covariance matrices (whatever covariance type was fitted).
    criterion: name of the information criterion used for the selection.
    scores: (n_candidates, 2) rows ``(k, criterion value)`` of every candidate fitted.
    log_likelihood: total log-likelihood of the fit data under this mixture.
    """

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    criterion: str
    scores: np.ndarray
    log_likelihood: float

    @property
    def k(self) -> int:
        return int(self.weights.shape[0])


def n_parameters(k: int, dim: int, covariance_type: str = "full") -> int:
    """Number of free parameters of a ``k``-component mixture in ``dim`` dimensions."""
    cov = {
        "full": k * dim * (dim + 1) // 2,
        "diag": k * dim,
        "spherical": k,
        "tied": dim * (dim + 1) // 2,
    }[covariance_type]
    return k * dim + cov + k - 1


def criterion_value(
    criterion: str, log_likelihood: float, n: int, k: int, dim: int, covariance_type: str = "full"
) -> float:
    """AIC, BIC or AICc of a mixture with total ``log_likelihood`` on ``n`` rows of ``dim`` columns.

    AICc is AIC + 2p(p + 1)/(n - p - 1), with ``p`` counting every column (the ALP column
    too); it is ``inf`` where ``n <= p + 1`` (too few rows for that many parameters).
    """
    p = n_parameters(k, dim, covariance_type)
    aic = -2.0 * log_likelihood + 2.0 * p
    if criterion == "aic":
        return aic
    if criterion == "bic":
        return -2.0 * log_likelihood + p * math.log(n)
    if criterion == "aicc":
        return aic + 2.0 * p * (p + 1) / (n - p - 1) if n - p - 1 > 0 else math.inf
    raise ValueError(f"unknown criterion {criterion!r}; allowed: {', '.join(CRITERIA)}")


def _full_covariances(cov: np.ndarray, cov_type: str, k: int, dim: int) -> np.ndarray:
    if cov_type == "full":
        return np.asarray(cov, dtype=np.float64)
    if cov_type == "diag":
        return np.stack([np.diag(c) for c in cov])
    if cov_type == "spherical":
        return np.stack([np.eye(dim) * c for c in cov])
    return np.repeat(np.asarray(cov, dtype=np.float64)[None], k, axis=0)  # tied


def _fit_sklearn(
    X: np.ndarray,
    ks: Sequence[int],
    seed: int,
    covariance_type: str,
    n_init: int,
    max_iter: int,
    tol: float,
    reg_covar: float,
) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray, float]]:
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture

    out = []
    n, dim = X.shape
    for k in ks:
        gm = GaussianMixture(
            n_components=k,
            covariance_type=covariance_type,
            n_init=n_init,
            max_iter=max_iter,
            tol=tol,
            reg_covar=reg_covar,
            init_params="kmeans",
            random_state=seed,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gm.fit(X)
        loglik = float(gm.score(X)) * n
        covs = _full_covariances(gm.covariances_, covariance_type, k, dim)
        out.append((k, gm.weights_.copy(), gm.means_.copy(), covs, loglik))
    return out


def _fit_numpy(
    X: np.ndarray, ks: Sequence[int], seed: int, max_iter: int, tol: float, reg_covar: float
) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray, float]]:
    from spalp.teachers._em import fit_gmm_candidates

    fits = fit_gmm_candidates(X, ks, seed=seed, max_iter=max_iter, tol=tol, reg_covar=reg_covar)
    return [(f.k, f.weights, f.means, f.covariances, float(f.log_likelihood)) for f in fits]


def fit_best_mixture(
    X: np.ndarray,
    ks: Sequence[int],
    *,
    seed: int,
    criterion: str = "aic",
    backend: str = "numpy",
    covariance_type: str = "full",
    n_init: int = 1,
    max_iter: int = 100,
    tol: float = 1e-3,
    reg_covar: float = 1e-6,
) -> Mixture | None:
    """Fit a mixture for every ``k`` in ``ks`` to ``X`` (n, D) ; return the lowest-criterion one.

    Candidates with more components than rows are skipped, and so are candidates whose fit is not
    usable (non-finite parameters or log-likelihood, covariances that are not positive definite:
    see :func:`spalp.teachers._checks.mixture_problem`; they are left out of ``scores`` too);
    ``None`` if no candidate could be fitted. Never happens on data of moderate magnitude.
    """
    from threadpoolctl import threadpool_limits

    X = np.ascontiguousarray(X, dtype=np.float64)
    n, dim = X.shape
    ks = [int(k) for k in ks if k <= n]
    if not ks:
        return None
    with threadpool_limits(limits=1):
        if backend == "sklearn":
            fits = _fit_sklearn(X, ks, seed, covariance_type, n_init, max_iter, tol, reg_covar)
        elif backend == "numpy":
            if covariance_type != "full" or n_init != 1:
                raise ValueError(
                    "the 'numpy' GMM backend fits full covariances with one EM init; use "
                    "gmm_backend='sklearn' for other covariance types or n_init > 1"
                )
            fits = _fit_numpy(X, ks, seed, max_iter, tol, reg_covar)
        else:
            raise ValueError(f"unknown GMM backend {backend!r}; allowed: {', '.join(BACKENDS)}")
    fits = [f for f in fits if mixture_problem(f[1], f[2], f[3], f[4], dim) is None]
    if not fits:
        return None
    scores = np.array(
        [(k, criterion_value(criterion, ll, n, k, dim, covariance_type)) for k, *_, ll in fits]
    )
    # Ties (and all-inf AICc) resolve to the smallest k: argmin returns the first.
    best = int(np.argmin(scores[:, 1]))
    _, weights, means, covs, loglik = fits[best]
    return Mixture(
        weights=np.asarray(weights, dtype=np.float64),
        means=np.asarray(means, dtype=np.float64),
        covariances=np.asarray(covs, dtype=np.float64),
        criterion=criterion,
        scores=scores,
        log_likelihood=loglik,
    )
