"""Batched EM for the candidate Gaussian mixtures that ALP-GMM fits at every refit.

ALP-GMM fits full-covariance Gaussian mixtures with k = 2..10 components to ~250 rows of
``[task..., ALP]`` and keeps the one with the lowest information criterion. Doing that with nine
separate scikit-learn ``GaussianMixture`` objects costs ~0.1 s per refit, mostly Python overhead
on tiny arrays. Here all candidates are fitted *together*, so each k-means or EM iteration is a
handful of vectorised numpy calls whatever the number of candidates: k-means keeps its centres in
a padded ``(C, K, D)`` array (C candidates, K = largest k, unused slots at infinite distance);
EM stacks the components of the still-running candidates flat and evaluates all densities, and
all count / first / second moments, with one matrix product each against the row features
``[1, x, vec(x x^T)]`` (rows centred on their mean first so no precision is lost).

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

import functools
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from threadpoolctl import ThreadpoolController

from spalp.schema import check_int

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
    return check_int(name, value, ge=minimum)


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


def _kmeans_pp(X: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Greedy k-means++ seeding: ``(k, D)`` centres chosen among the rows of X."""
    n = X.shape[0]
    n_trials = 2 + int(math.log(k))
    centers = np.empty((k, X.shape[1]))
    first = int(rng.integers(n))
    centers[0] = X[first]
    closest = ((X - X[first]) ** 2).sum(axis=1)
    potential = closest.sum()
    for c in range(1, k):
        # Sample candidates with probability proportional to the squared distance to the nearest
        # centre so far, keep the one that lowers the total potential most.
        cumulative = np.cumsum(closest)
        draws = rng.random(n_trials) * potential
        cand = np.minimum(np.searchsorted(cumulative, draws), n - 1)
        cand_dists = np.minimum(closest, ((X[None] - X[cand][:, None]) ** 2).sum(axis=2))
        cand_pot = cand_dists.sum(axis=1)
        best = int(np.argmin(cand_pot))
        centers[c] = X[cand[best]]
        closest = cand_dists[best]
        potential = cand_pot[best]
    return centers


def _kmeans_labels(X: np.ndarray, initial_centers: list[np.ndarray]) -> np.ndarray:
    """Batched Lloyd k-means from ``(k_c, D)`` initial centres per candidate.

    Returns ``(n, C)`` hard labels in ``[0, k_c)``. Centres live in a padded ``(C, K, D)``
    array whose padded slots get infinite distance.
    """
    n, d = X.shape
    ks = [len(c) for c in initial_centers]
    n_cand, k_max = len(ks), max(ks)
    valid = np.arange(k_max)[None, :] < np.asarray(ks)[:, None]  # (C, K)
    centers = np.zeros((n_cand, k_max, d))
    for c, init in enumerate(initial_centers):
        centers[c, : len(init)] = init
    tol = _KMEANS_REL_TOL * float(np.mean(np.var(X, axis=0)))
    labels = np.full((n, n_cand), -1, dtype=np.intp)
    active = np.ones(n_cand, dtype=bool)
    strict = np.zeros(n_cand, dtype=bool)
    offset = np.arange(n_cand) * k_max
    pad_dist = np.where(valid, 0.0, np.inf).ravel()
    for _ in range(_KMEANS_MAX_ITER):
        if not active.any():
            break
        new_labels = _nearest(X, centers, pad_dist)
        flat = (new_labels + offset).ravel()
        counts = np.bincount(flat, minlength=n_cand * k_max).reshape(n_cand, k_max)
        sums = np.stack(
            [np.bincount(flat, weights=np.repeat(X[:, j], n_cand), minlength=n_cand * k_max)
             for j in range(d)],
            axis=-1,
        ).reshape(n_cand, k_max, d)
        new_centers = centers.copy()
        filled = counts > 0
        new_centers[filled] = sums[filled] / counts[filled][:, None]
        empty = valid & ~filled
        for c in np.flatnonzero(empty.any(axis=1) & active):
            _relocate_empty(X, new_labels[:, c], centers[c], new_centers[c], counts[c], sums[c],
                            empty[c])
        shift = ((new_centers - centers) ** 2).sum(axis=(1, 2))
        same = np.all(new_labels == labels, axis=0)
        # Candidates that already stopped keep their centres and labels.
        centers[active] = new_centers[active]
        labels[:, active] = new_labels[:, active]
        strict[active] = same[active]
        active &= ~(same | (shift <= tol))
    # Where Lloyd stopped on the centre shift (or the iteration cap), label with the final centres.
    redo = ~strict
    if redo.any():
        labels[:, redo] = _nearest(X, centers, pad_dist)[:, redo]
    return labels


def _nearest(X: np.ndarray, centers: np.ndarray, pad_dist: np.ndarray) -> np.ndarray:
    """Index ``(n, C)`` of the nearest centre of each candidate; centers ``(C, K, D)``."""
    n_cand, k_max, d = centers.shape
    flat = centers.reshape(-1, d)
    # ||x - c||^2 without the ||x||^2 term, which does not change the argmin.
    dist = (flat * flat).sum(axis=1) + pad_dist - 2.0 * (X @ flat.T)
    return np.argmin(dist.reshape(-1, n_cand, k_max), axis=2)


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


class _Components:
    """Parameters of the components of a set of candidates, stacked flat (M components).

    The components of each candidate are contiguous; ``sizes`` gives their numbers (one per
    candidate) and ``starts`` the first index of each block. Densities are evaluated through
    one matrix product with the features ``F = [1, x, vec(x x^T)]`` of the rows.
    """

    def __init__(
        self,
        sizes: np.ndarray,
        weights: np.ndarray,
        means: np.ndarray,
        cov: np.ndarray,
    ) -> None:
        self.sizes = sizes
        self.starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        self.weights = weights  # (M,)
        self.means = means  # (M, D)
        self.cov = cov  # (M, D, D)
        try:
            chol = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError as err:
            raise ValueError(
                "a component covariance is not positive definite; the data are degenerate for "
                "these k and reg_covar, increase reg_covar (> 0) or use fewer components"
            ) from err
        inv_chol = np.linalg.inv(chol)
        self.precision = np.swapaxes(inv_chol, -1, -2) @ inv_chol  # (M, D, D)
        # log N(x) = const + log_det_half - maha / 2, log_det_half = log det(cov)^(-1/2)
        self.log_det_half = -np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)

    def log_prob(self, F: np.ndarray) -> np.ndarray:
        """``(n, M)`` log of weight times density of every row under every component."""
        d = self.means.shape[1]
        prec_mean = np.einsum("mij,mj->mi", self.precision, self.means)
        # maha = x' P x - 2 x' P mu + mu' P mu, as coefficients of the features F.
        coef = np.concatenate(
            [
                np.einsum("mi,mi->m", self.means, prec_mean)[:, None],
                -2.0 * prec_mean,
                self.precision.reshape(-1, d * d),
            ],
            axis=1,
        )
        maha = F @ coef.T
        const = self.log_det_half + np.log(self.weights) - 0.5 * d * _LOG_2PI
        return const - 0.5 * maha

    def e_step(self, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-row log-likelihoods ``(n, C)`` and responsibilities ``(n, M)``."""
        log_prob = self.log_prob(F)
        top = np.maximum.reduceat(log_prob, self.starts, axis=1)
        shifted = np.exp(log_prob - np.repeat(top, self.sizes, axis=1))
        total = np.add.reduceat(shifted, self.starts, axis=1)
        resp = shifted / np.repeat(total, self.sizes, axis=1)
        return np.log(total) + top, resp


def _m_step(
    F: np.ndarray, d: int, resp: np.ndarray, sizes: np.ndarray, reg_covar: float
) -> _Components:
    """M-step from features ``F (n, 1 + D + D*D)`` and responsibilities ``(n, M)``."""
    moments = resp.T @ F  # (M, 1 + D + D*D): counts, first and second moments
    nk = moments[:, 0] + _COUNT_EPS
    means = moments[:, 1 : 1 + d] / nk[:, None]
    second = moments[:, 1 + d :].reshape(-1, d, d) / nk[:, None, None]
    cov = second - means[:, :, None] * means[:, None, :]
    idx = np.arange(d)
    cov[:, idx, idx] += reg_covar
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    weights = nk / np.repeat(np.add.reduceat(nk, starts), sizes)
    try:
        return _Components(sizes, weights, means, cov)
    except ValueError:
        # E[xx'] - mu mu' can lose positive definiteness to rounding when reg_covar is ~0 or the
        # data are far from order 1; the centred two-pass formula cannot, so redo it that way.
        X = F[:, 1 : 1 + d]
        diff = X - means[:, None, :]  # (M, n, D)
        cov = np.swapaxes(resp.T[:, :, None] * diff, 1, 2) @ diff / nk[:, None, None]
        cov[:, idx, idx] += reg_covar
        return _Components(sizes, weights, means, cov)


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
    # Tiny matrices: BLAS threads only add synchronisation overhead.
    with _blas_controller().limit(limits=1):
        init = [_kmeans_pp(X, k, rng) for k, rng in zip(ks_kept, _candidate_rngs(seed, ks_kept),
                                                          strict=True)]
        return _fit(X, init, max_iter, float(tol), float(reg_covar))


@functools.cache
def _blas_controller() -> ThreadpoolController:
    # Scanning the loaded libraries costs ~1 ms, as much as a tenth of a whole fit: do it once.
    # numpy's BLAS is loaded with numpy, so the libraries that matter here are all found.
    return ThreadpoolController()


def _candidate_rngs(seed: int, ks: list[int]) -> list[np.random.Generator]:
    """One generator per k: child ``(k,)`` of ``np.random.default_rng(seed)``'s seed sequence."""
    root = np.random.default_rng(seed).bit_generator.seed_seq
    return [
        np.random.default_rng(np.random.SeedSequence(root.entropy, spawn_key=(k,)))
        for k in ks
    ]


def _features(X: np.ndarray) -> np.ndarray:
    """``(n, 1 + D + D*D)`` features ``[1, x, vec(x x^T)]`` of the rows."""
    n, d = X.shape
    outer = (X[:, :, None] * X[:, None, :]).reshape(n, d * d)
    return np.concatenate([np.ones((n, 1)), X, outer], axis=1)


def _fit(
    X: np.ndarray,
    initial_centers: list[np.ndarray],
    max_iter: int,
    tol: float,
    reg_covar: float,
) -> list[GMMFit]:
    """EM for all candidates from k-means started at ``initial_centers`` (one ``(k, D)`` each)."""
    n, d = X.shape
    ks = [len(c) for c in initial_centers]
    n_cand = len(ks)
    # Centring loses no precision in the distance and second-moment formulas to large offsets.
    centre = X.mean(axis=0)
    X = X - centre
    labels = _kmeans_labels(X, [c - centre for c in initial_centers])  # (n, C)
    F = _features(X)
    sizes = np.asarray(ks, dtype=np.intp)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    resp = np.zeros((n, int(sizes.sum())))
    resp[np.arange(n)[:, None], labels + starts] = 1.0
    comps = _m_step(F, d, resp, sizes, reg_covar)

    # Final per-candidate state, filled in as candidates stop.
    done_comps: list[_Components | None] = [None] * n_cand
    n_iter = np.zeros(n_cand, dtype=np.intp)
    converged = np.zeros(n_cand, dtype=bool)
    active = np.arange(n_cand)  # candidate ids in comps, in order
    lower = np.full(n_cand, -np.inf)
    for it in range(1, max_iter + 1):
        # The E-step's per-row log-likelihoods average to the bound of the *current* parameters.
        log_norm, resp = comps.e_step(F)
        comps = _m_step(F, d, resp, comps.sizes, reg_covar)
        bound = log_norm.mean(axis=0)
        stop = np.abs(bound - lower[active]) < tol
        lower[active] = bound
        n_iter[active] = it
        converged[active[stop]] = True
        if it == max_iter:
            stop[:] = True
        if stop.any():
            for j in np.flatnonzero(stop):
                done_comps[active[j]] = _subset(comps, np.array([j]))
            keep = np.flatnonzero(~stop)
            if keep.size == 0:
                break
            comps = _subset(comps, keep)
            active = active[keep]

    fits = []
    for c, k in enumerate(ks):
        final = done_comps[c]
        assert final is not None
        log_norm, _ = final.e_step(F)
        arrays = [final.weights.copy(), final.means + centre, final.cov.copy()]
        for a in arrays:
            a.flags.writeable = False
        fits.append(
            GMMFit(k, *arrays, float(log_norm.sum()), int(n_iter[c]), bool(converged[c]))
        )
    return fits


def _subset(comps: _Components, keep: np.ndarray) -> _Components:
    """The components of the candidates at positions ``keep`` of ``comps``."""
    idx = np.concatenate([np.arange(comps.starts[j], comps.starts[j] + comps.sizes[j])
                          for j in keep])
    # Refactoring the covariances again is deterministic, so the copies are bit-identical.
    return _Components(comps.sizes[keep], comps.weights[idx], comps.means[idx], comps.cov[idx])
