"""Batched EM for the candidate Gaussian mixtures that ALP-GMM fits at every refit.

ALP-GMM fits full-covariance Gaussian mixtures with k = 2..10 components to ~250 rows of
``[task..., ALP]`` and keeps the one with the lowest information criterion. Doing that with nine
separate scikit-learn ``GaussianMixture`` objects costs ~0.1 s per refit, mostly Python overhead
on tiny arrays. Here all candidates are fitted *together*: their components are stacked into
padded ``(C, K)`` arrays (C candidates, K = largest k, unused slots masked out), so each k-means
or EM iteration is a handful of vectorised numpy calls whatever the number of candidates.

The semantics follow ``sklearn.mixture.GaussianMixture(covariance_type="full", n_init=1,
init_params="kmeans")``:

* initialisation: one k-means run per candidate (greedy k-means++ seeding with
  ``2 + floor(ln k)`` local trials, then Lloyd iterations until the labels stop changing or the
  squared centre shift falls to ``1e-4 * mean column variance``; at most 300 iterations; empty
  clusters are moved to the points farthest from their centres); the hard labels give the
  initial responsibilities;
* each EM iteration is an E-step (responsibilities under the current parameters, whose mean
  per-row log-likelihood is the "lower bound"), then an M-step (``10 * eps`` added to every
  component count so empty components stay alive, ``reg_covar`` added to covariance
  diagonals, weights normalised to sum 1);
* a candidate stops when the lower bound changes by less than ``tol`` (converged) or after
  ``max_iter`` iterations; its parameters are those of its last M-step;
* the reported log-likelihood is the total over rows under those final parameters (what
  ``GaussianMixture.score(X) * n`` gives, and what its ``aic``/``bic`` use).

The random streams differ from scikit-learn's (numpy ``Generator`` instead of ``RandomState``),
so individual fits may land in other local optima than scikit-learn's with the same seed.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

__all__ = ["GMMFit", "fit_gmm_candidates"]

_LOG_2PI = math.log(2.0 * math.pi)
# scikit-learn adds this to every component count so that empty components keep finite means.
_COUNT_EPS = 10.0 * np.finfo(np.float64).eps
_KMEANS_MAX_ITER = 300
_KMEANS_REL_TOL = 1e-4


@dataclass(frozen=True, eq=False)
class GMMFit:
    """One fitted Gaussian mixture with full covariances (arrays are read-only).

    Attributes:
        k: number of components.
        weights: ``(k,)`` mixture weights, summing to 1.
        means: ``(k, D)`` component means, in the units of the fitted data.
        covariances: ``(k, D, D)`` component covariances (``reg_covar`` already added to the
            diagonals), in squared data units.
        log_likelihood: total log-likelihood of the fitted rows under this model (sum over the
            n rows, natural log, densities in data units).
        n_iter: number of EM iterations run (each is one E-step and one M-step).
        converged: whether the change of the mean per-row lower bound fell below ``tol``
            before ``max_iter`` iterations.
    """

    k: int
    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    log_likelihood: float
    n_iter: int
    converged: bool

    @property
    def n_features(self) -> int:
        """Dimension D of the fitted rows."""
        return int(self.means.shape[1])

    @property
    def n_parameters(self) -> int:
        """Free parameters: ``k*D`` means + ``k*D*(D+1)/2`` covariances + ``k-1`` weights."""
        d = self.n_features
        return self.k * d + self.k * d * (d + 1) // 2 + self.k - 1

    @property
    def aic(self) -> float:
        """Akaike information criterion ``-2 logL + 2 p`` (lower is better)."""
        return -2.0 * self.log_likelihood + 2.0 * self.n_parameters


def _check_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if int(value) < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_inputs(
    X: np.ndarray, ks: Sequence[int], seed: int, max_iter: int, tol: float, reg_covar: float
) -> tuple[np.ndarray, list[int]]:
    X = np.asarray(X)
    if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
        raise ValueError(f"X must be a 2-D array of shape (n, D) with n, D >= 1, got {X.shape}")
    if not np.issubdtype(X.dtype, np.number) or np.iscomplexobj(X):
        raise ValueError(f"X must hold real numbers, got dtype {X.dtype}")
    X = np.ascontiguousarray(X, dtype=np.float64)
    if not np.all(np.isfinite(X)):
        raise ValueError("X must be finite (no NaN or inf)")
    ks_list = [_check_int("every k in ks", k, 1) for k in ks]
    if len(set(ks_list)) != len(ks_list):
        raise ValueError(f"ks must not repeat a value, got {ks_list}")
    _check_int("seed", seed, 0)
    _check_int("max_iter", max_iter, 1)
    if not (isinstance(tol, numbers.Real) and math.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be a finite number >= 0, got {tol!r}")
    if not (isinstance(reg_covar, numbers.Real) and math.isfinite(reg_covar) and reg_covar >= 0):
        raise ValueError(f"reg_covar must be a finite number >= 0, got {reg_covar!r}")
    return X, ks_list


def _sq_dists(X: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances ``(..., m, n)`` from ``centers (..., m, D)`` to ``X (n, D)``."""
    diff = X - centers[..., :, None, :]
    return np.einsum("...nd,...nd->...n", diff, diff)


def _kmeans_pp(X: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Greedy k-means++ seeding: ``(k, D)`` centres chosen among the rows of X."""
    n = X.shape[0]
    n_trials = 2 + int(math.log(k))
    centers = np.empty((k, X.shape[1]))
    first = int(rng.integers(n))
    centers[0] = X[first]
    closest = _sq_dists(X, X[first][None])[0]
    potential = closest.sum()
    for c in range(1, k):
        # Sample candidates with probability proportional to the squared distance to the nearest
        # centre so far, keep the one that lowers the total potential most.
        cumulative = np.cumsum(closest)
        draws = rng.random(n_trials) * potential
        cand = np.minimum(np.searchsorted(cumulative, draws), n - 1)
        cand_dists = np.minimum(closest, _sq_dists(X, X[cand]))
        cand_pot = cand_dists.sum(axis=1)
        best = int(np.argmin(cand_pot))
        centers[c] = X[cand[best]]
        closest = cand_dists[best]
        potential = cand_pot[best]
    return centers


def _kmeans_labels(X: np.ndarray, ks: list[int], rngs: list[np.random.Generator]) -> np.ndarray:
    """Batched Lloyd k-means for all candidates; returns ``(C, n)`` hard labels."""
    n, d = X.shape
    n_cand, k_max = len(ks), max(ks)
    valid = np.arange(k_max)[None, :] < np.asarray(ks)[:, None]  # (C, K)
    centers = np.zeros((n_cand, k_max, d))
    for c, (k, rng) in enumerate(zip(ks, rngs, strict=True)):
        centers[c, :k] = _kmeans_pp(X, k, rng)
    tol = _KMEANS_REL_TOL * float(np.mean(np.var(X, axis=0)))
    labels = np.full((n_cand, n), -1, dtype=np.intp)
    active = np.arange(n_cand)
    strict = np.zeros(n_cand, dtype=bool)
    comp = np.arange(k_max)
    for _ in range(_KMEANS_MAX_ITER):
        if active.size == 0:
            break
        cen = centers[active]
        dist = _sq_dists(X, cen)  # (A, K, n)
        dist[~valid[active]] = np.inf
        new_labels = np.argmin(dist, axis=1)  # (A, n)
        onehot = (new_labels[:, None, :] == comp[None, :, None]).astype(np.float64)
        counts = onehot.sum(axis=2)  # (A, K)
        sums = onehot @ X  # (A, K, D)
        new_cen = cen.copy()
        filled = counts > 0
        new_cen[filled] = sums[filled] / counts[filled][:, None]
        empty = valid[active] & ~filled
        for a in np.flatnonzero(empty.any(axis=1)):
            _relocate_empty(X, new_labels[a], cen[a], new_cen[a], counts[a], sums[a], empty[a])
        shift = ((new_cen - cen) ** 2).sum(axis=(1, 2))
        same = np.all(new_labels == labels[active], axis=1)
        centers[active] = new_cen
        labels[active] = new_labels
        strict[active] = same
        active = active[~(same | (shift <= tol))]
    # Where Lloyd stopped on the centre shift (or the iteration cap), label with the final centres.
    redo = np.flatnonzero(~strict)
    if redo.size:
        dist = _sq_dists(X, centers[redo])
        dist[~valid[redo]] = np.inf
        labels[redo] = np.argmin(dist, axis=1)
    return labels


def _relocate_empty(
    X: np.ndarray,
    labels: np.ndarray,
    old_centers: np.ndarray,
    new_centers: np.ndarray,
    counts: np.ndarray,
    sums: np.ndarray,
    empty: np.ndarray,
) -> None:
    """Move empty clusters onto the rows farthest from their centres (in place on new_centers)."""
    empty_ids = np.flatnonzero(empty)
    dist = ((X - old_centers[labels]) ** 2).sum(axis=1)
    # Stable sort so ties are broken by row index, deterministically.
    far = np.argsort(-dist, kind="stable")[: empty_ids.size]
    for cluster, row in zip(empty_ids, far, strict=False):
        owner = labels[row]
        new_centers[cluster] = X[row]
        if counts[owner] > 1:
            # The moved row no longer counts for the cluster it came from.
            sums[owner] -= X[row]
            counts[owner] -= 1
            new_centers[owner] = sums[owner] / counts[owner]


def _precision_cholesky(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Upper factors ``P`` (``P @ P.T = inv(cov)``) and ``log det P``, stacked ``(..., D, D)``."""
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError as err:
        raise ValueError(
            "a component covariance is not positive definite; the data are degenerate for "
            "these k and reg_covar, increase reg_covar (> 0) or use fewer components"
        ) from err
    d = cov.shape[-1]
    inv_chol = np.linalg.solve(chol, np.broadcast_to(np.eye(d), cov.shape))
    prec_chol = np.swapaxes(inv_chol, -1, -2)
    log_det = np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)
    return prec_chol, -log_det


def _m_step(
    X: np.ndarray, resp: np.ndarray, valid: np.ndarray, reg_covar: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weights ``(A, K)``, means ``(A, K, D)`` and covariances ``(A, K, D, D)`` from resp.

    ``resp`` is ``(A, K, n)``.

    Masked (padded) slots get zero weight, zero mean and identity covariance.
    """
    d = X.shape[1]
    nk = resp.sum(axis=2) + _COUNT_EPS
    means = (resp @ X) / nk[..., None]
    diff = X - means[..., None, :]  # (A, K, n, D)
    cov = np.swapaxes(resp[..., None] * diff, -1, -2) @ diff / nk[..., None, None]
    diag = np.arange(d)
    cov[..., diag, diag] += reg_covar
    nk = np.where(valid, nk, 0.0)
    weights = nk / nk.sum(axis=1, keepdims=True)
    cov[~valid] = np.eye(d)
    means[~valid] = 0.0
    return weights, means, cov


def _e_step(
    X: np.ndarray,
    log_weights: np.ndarray,
    means: np.ndarray,
    prec_chol: np.ndarray,
    log_det: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-row log-likelihoods ``(A, n)`` and log responsibilities ``(A, K, n)``.

    Masked slots must carry ``log_weights = -inf``.
    """
    d = X.shape[1]
    y = X @ prec_chol - (means[..., None, :] @ prec_chol)  # (A, K, n, D)
    maha = np.einsum("aknd,aknd->akn", y, y)
    log_prob = (-0.5 * (d * _LOG_2PI + maha) + log_det[..., None]) + log_weights[..., None]
    top = log_prob.max(axis=1, keepdims=True)  # finite: every candidate has a live slot
    log_norm = np.log(np.exp(log_prob - top).sum(axis=1)) + top[:, 0, :]
    return log_norm, log_prob - log_norm[:, None, :]


def _log_weights(weights: np.ndarray, valid: np.ndarray) -> np.ndarray:
    out = np.full(weights.shape, -np.inf)
    out[valid] = np.log(weights[valid])
    return out


def fit_gmm_candidates(
    X: np.ndarray,
    ks: Sequence[int],
    *,
    seed: int,
    max_iter: int = 100,
    tol: float = 1e-3,
    reg_covar: float = 1e-6,
) -> list[GMMFit]:
    """Fit one full-covariance Gaussian mixture per number of components in ``ks``, batched.

    Args:
        X: ``(n, D)`` data rows (converted to float64; must be finite).
        ks: numbers of components, each >= 1 and distinct; any ``k > n`` is skipped silently.
        seed: non-negative integer. The k-means initialisation of the candidate with k
            components draws from the child ``SeedSequence`` with spawn key ``(k,)`` of
            ``np.random.default_rng(seed)``'s seed sequence, so a candidate's fit does not
            depend on which other ks are requested, nor on their order.
        max_iter: maximum EM iterations per candidate (>= 1).
        tol: convergence threshold on the change of the mean per-row log-likelihood bound.
        reg_covar: non-negative constant added to every covariance diagonal (squared data units).

    Returns:
        One :class:`GMMFit` per kept k, in the order of ``ks``. Same X and seed give
        bit-identical output.

    Raises:
        ValueError: on malformed arguments, or if a covariance is not positive definite (only
            possible with ``reg_covar = 0`` on degenerate data).
    """
    X, ks_list = _check_inputs(X, ks, seed, max_iter, tol, reg_covar)
    n = X.shape[0]
    ks_kept = [k for k in ks_list if k <= n]
    if not ks_kept:
        return []
    root = np.random.default_rng(seed).bit_generator.seed_seq
    rngs = [
        np.random.default_rng(
            np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, k))
        )
        for k in ks_kept
    ]
    # Tiny matrices: BLAS threads only add synchronisation overhead.
    with threadpool_limits(1):
        return _fit(X, ks_kept, rngs, max_iter, float(tol), float(reg_covar))


def _fit(
    X: np.ndarray,
    ks: list[int],
    rngs: list[np.random.Generator],
    max_iter: int,
    tol: float,
    reg_covar: float,
) -> list[GMMFit]:
    n_cand, k_max = len(ks), max(ks)
    valid = np.arange(k_max)[None, :] < np.asarray(ks)[:, None]  # (C, K)

    labels = _kmeans_labels(X, ks, rngs)
    resp = (labels[:, None, :] == np.arange(k_max)[None, :, None]).astype(np.float64)
    weights, means, cov = _m_step(X, resp, valid, reg_covar)
    prec_chol, log_det = _precision_cholesky(cov)

    n_iter = np.zeros(n_cand, dtype=np.intp)
    converged = np.zeros(n_cand, dtype=bool)
    lower = np.full(n_cand, -np.inf)
    active = np.arange(n_cand)
    for it in range(1, max_iter + 1):
        va = valid[active]
        # The E-step's per-row log-likelihoods average to the bound of the *current* parameters.
        log_norm, log_resp = _e_step(
            X, _log_weights(weights[active], va), means[active], prec_chol[active],
            log_det[active],
        )
        w_a, m_a, c_a = _m_step(X, np.exp(log_resp), va, reg_covar)
        p_a, ld_a = _precision_cholesky(c_a)
        weights[active], means[active], cov[active] = w_a, m_a, c_a
        prec_chol[active], log_det[active] = p_a, ld_a
        bound = log_norm.mean(axis=1)
        done = np.abs(bound - lower[active]) < tol
        lower[active] = bound
        n_iter[active] = it
        converged[active[done]] = True
        active = active[~done]
        if active.size == 0:
            break

    log_norm, _ = _e_step(X, _log_weights(weights, valid), means, prec_chol, log_det)
    total = log_norm.sum(axis=1)
    fits = []
    for c, k in enumerate(ks):
        arrays = [weights[c, :k].copy(), means[c, :k].copy(), cov[c, :k].copy()]
        for a in arrays:
            a.flags.writeable = False
        fits.append(
            GMMFit(k, *arrays, float(total[c]), int(n_iter[c]), bool(converged[c]))
        )
    return fits
