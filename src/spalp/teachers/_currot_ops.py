"""The numerical parts of the CURROT teacher (Klink et al., 2022), as pure functions.

Everything here works in the teacher's internal coordinates: task units shifted to the lower
bound and divided by one number, the largest range, so that the geometry is the reference's
(isotropic, in task units) up to a common scale while every squared distance stays below the
dimension. Returns (the regression's targets) are scaled by a power of two by the caller. Every
random draw comes from the ``numpy.random.Generator`` passed in.

- :func:`kernel_regression`: the Nadaraya-Watson estimate of the return at query points;
- :func:`sliced_wasserstein_step`: the movement of each particle towards target samples along
  a sliced optimal-transport plan;
- :func:`ball_candidates`: candidate positions in a (half) ball around each particle;
- :func:`interpolate`: one update of the particles;
- :func:`buffer_update` and :func:`buffer_draw`: the success buffer.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

__all__ = [
    "N_CANDIDATES",
    "N_DIRECTIONS",
    "N_NEIGHBOURS",
    "RADIUS_SCALE",
    "ball_candidates",
    "buffer_draw",
    "buffer_update",
    "interpolate",
    "kernel_regression",
    "sliced_wasserstein_step",
]

#: Candidate positions per particle and update, and random directions of the sliced
#: Wasserstein plan (the reference's 100 and 100).
N_CANDIDATES, N_DIRECTIONS = 100, 100
#: The regression uses the training points within ``RADIUS_SCALE`` bandwidths of a query, or
#: the ``N_NEIGHBOURS`` nearest if there are none (the reference's 3 and 10).
RADIUS_SCALE, N_NEIGHBOURS = 3.0, 10
#: Query-by-training entries per block of the regression (bounds its memory: 32 MiB).
_BLOCK_ENTRIES = 1 << 22
#: Rejection rounds of the success buffer's noisy draws before they are clipped (the reference's).
_REDRAWS = 10
#: Largest standard deviation of that noise, in internal units (the box is at most 1 wide).
_MAX_STD = 1e6


def _squared_distances(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``(len(x), len(y))`` squared Euclidean distances."""
    return cdist(x, y, "sqeuclidean")


def kernel_regression(
    train_x: np.ndarray, train_y: np.ndarray, queries: np.ndarray, bandwidth: float
) -> np.ndarray:
    """Nadaraya-Watson estimate at ``queries`` (``(..., d)``) from ``(train_x, train_y)``.

    Gaussian weights ``exp(-|q - x|^2 / (2 bandwidth^2))`` over the training points within
    ``RADIUS_SCALE * bandwidth`` of the query, or over its ``N_NEIGHBOURS`` nearest if there are
    none. The estimate is clipped to ``[min(train_y), max(train_y)]``, where it lies exactly.
    """
    flat = queries.reshape(-1, queries.shape[-1])
    out = np.empty(len(flat))
    with np.errstate(over="ignore", under="ignore"):
        twice = 2.0 * bandwidth * bandwidth
        radius = (RADIUS_SCALE * bandwidth) ** 2
    scale = 1e300 if twice < 1e-300 else 1.0 / twice
    k = min(N_NEIGHBOURS, len(train_x))
    block = max(1, _BLOCK_ENTRIES // len(train_x))
    for start in range(0, len(flat), block):
        dist = _squared_distances(flat[start : start + block], train_x)
        used = dist <= radius
        lonely = np.flatnonzero(~used.any(axis=1))
        if lonely.size:
            nearest = np.argpartition(dist[lonely], k - 1, axis=1)[:, :k]
            used[lonely[:, None], nearest] = True
        out[start : start + block] = _weighted_means(dist, used, train_y, scale)
    return np.clip(out, train_y.min(), train_y.max()).reshape(queries.shape[:-1])


def _weighted_means(dist: np.ndarray, used: np.ndarray, y: np.ndarray, scale: float) -> np.ndarray:
    """Per row of ``dist``, the mean of ``y`` weighted by ``exp(-scale * dist)`` over the
    ``used`` entries (which hold the row's nearest point, so its weight, scaled to 1, is the
    largest): over the used entries alone where they are few, else over the whole matrix."""
    nearest = dist.min(axis=1)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        if np.count_nonzero(used) <= used.size // 4:
            rows, cols = np.nonzero(used)
            weights = np.exp((nearest[rows] - dist[rows, cols]) * scale)
            total = np.bincount(rows, weights=weights, minlength=len(dist))
            return np.bincount(rows, weights=weights * y[cols], minlength=len(dist)) / total
        weights = np.subtract(nearest[:, None], dist)
        weights *= scale
        np.exp(weights, out=weights)
    if not used.all():
        weights *= used
    return (weights @ y) / weights.sum(axis=1)


def sliced_wasserstein_step(
    source: np.ndarray, target: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """The movement ``(n, d)`` of each source point towards ``target`` (``n`` points too).

    Along each of :data:`N_DIRECTIONS` random unit directions the projections are matched in
    sorted order (the 1-D optimal transport plan); a point's movement is the mean over the
    directions of its projected gap times the direction.
    """
    directions = rng.standard_normal((N_DIRECTIONS, source.shape[1]))
    norms = np.linalg.norm(directions, axis=1, keepdims=True)
    directions = np.divide(directions, norms, out=np.zeros_like(directions), where=norms > 0)
    src, tgt = directions @ source.T, directions @ target.T
    ranks = np.argsort(np.argsort(src, axis=1, kind="stable"), axis=1, kind="stable")
    gaps = np.take_along_axis(np.sort(tgt, axis=1), ranks, axis=1) - src
    return gaps.T @ directions / N_DIRECTIONS


def ball_candidates(
    samples: np.ndarray,
    goals: np.ndarray,
    radius: float,
    half_ball: np.ndarray,
    box: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """``(n, N_CANDIDATES, d)`` candidates around each of the ``n`` samples, clipped to
    ``[0, box]``: one set of points uniform in the unit ball, scaled by ``min(radius, |goal -
    sample|)``; for the samples flagged in ``half_ball`` the points on the far side of the goal
    are mirrored onto its side (the half ball towards the goal)."""
    d = samples.shape[1]
    direction = rng.standard_normal((N_CANDIDATES, d))
    norms = np.linalg.norm(direction, axis=1, keepdims=True)
    direction = np.divide(direction, norms, out=np.zeros_like(direction), where=norms > 0)
    noise = rng.random((N_CANDIDATES, 1)) ** (1.0 / d) * direction
    dirs = goals - samples
    sq = np.einsum("ij,ij->i", dirs, dirs)
    unit = np.divide(dirs, sq[:, None], out=np.zeros_like(dirs), where=sq[:, None] > 0)
    along = unit @ noise.T  # <dir, noise> / |dir|^2, (n, N_CANDIDATES)
    mirrored = noise[None] - 2.0 * along[..., None] * dirs[:, None, :]
    moved = np.where((along > 0)[..., None] | ~half_ball[:, None, None], noise[None], mirrored)
    scales = np.minimum(radius, np.sqrt(sq))[:, None, None]
    return np.clip(samples[:, None, :] + scales * moved, 0.0, box)


def interpolate(
    particles: np.ndarray,
    successes: np.ndarray,
    targets: np.ndarray,
    model: Any,
    perf_lb: float,
    radius: float,
    box: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """One update of the particles (a new ``(n, d)`` array).

    Particles whose predicted return is below ``perf_lb`` are first replaced by success samples
    (an optimal assignment by squared distance, among the successes predicted at or above
    ``perf_lb`` if there are enough of them); the particles are then moved along the sliced
    Wasserstein plan towards ``targets``, and each goes to the candidate of
    :func:`ball_candidates` closest to its goal among those predicted above ``perf_lb``, or, if
    none is, to the candidate predicted best.
    """
    particles = particles.copy()
    reached = model(particles) >= perf_lb
    replace = np.flatnonzero(~reached)
    if replace.size:
        valid = model(successes) >= perf_lb
        pool, pool_ok = successes, valid
        if valid.sum() >= replace.size:
            pool, pool_ok = successes[valid], np.ones(int(valid.sum()), dtype=bool)
        cols = linear_sum_assignment(_squared_distances(particles[replace], pool))[1]
        particles[replace] = pool[cols]
        reached[replace] = pool_ok[cols]
    goals = particles + sliced_wasserstein_step(particles, targets, rng)
    candidates = ball_candidates(particles, goals, radius, reached, box, rng)
    distances = np.linalg.norm(candidates - goals[:, None, :], axis=-1)
    performance = model(candidates)
    feasible = performance > perf_lb
    distances[~feasible] = np.inf
    best = np.where(feasible.any(axis=1), distances.argmin(axis=1), performance.argmax(axis=1))
    return candidates[np.arange(len(particles)), best]


def _half_gap(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """``(a - b) / 2`` without overflow for any finite ``a``, ``b``."""
    return np.asarray(a, dtype=np.float64) / 2.0 - np.asarray(b, dtype=np.float64) / 2.0


def buffer_update(
    buffer: tuple[np.ndarray, np.ndarray],
    batch: tuple[np.ndarray, np.ndarray],
    delta: float,
    delta_reached: bool,
    max_size: int,
    targets: np.ndarray,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The success buffer after a batch: ``(contexts, returns, added, delta_reached)``, with
    ``added`` flagging the batch's episodes that entered it.

    Before ``delta`` is reached the buffer is kept sorted by return: the batch's episodes at or
    above its median replace as many of its lowest entries (at most half of them plus one), and
    only the ``max_size`` best are kept; ``delta`` counts as reached once the median of the
    buffer before the batch exceeds it. After, episodes at or above ``delta`` replace the
    buffer's entries below it (the lowest first) or fill it; in a full buffer of successes the
    ``max_size`` entries of the buffer and the batch's successes assigned to ``targets`` by an
    optimal assignment by squared distance are kept. Ties in the returns (binary rewards) are
    broken at random, as the reference's unstable sorts scramble them.
    """
    contexts, returns = buffer
    new_c, new_r = batch
    n = len(returns)
    if not delta_reached:
        added = new_r >= returns[n // 2] if n else np.ones(len(new_r), dtype=bool)
        drop = min(n // 2 + 1, int(added.sum())) if n else 0
        all_r = np.concatenate((new_r[added], returns[drop:]))
        all_c = np.concatenate((new_c[added], contexts[drop:]))
        order = np.lexsort((rng.random(len(all_r)), all_r))[-max_size:]
        kept = np.zeros(len(all_r), dtype=bool)
        kept[order] = True
        added[added] = kept[: int(added.sum())]
        reached = bool(n) and bool(returns[n // 2] > delta)
        return all_c[order], all_r[order], added, reached
    added = new_r >= delta
    if not added.any():
        return contexts, returns, added, True
    below = returns < delta
    if not below.any() and n >= max_size:
        all_c = np.concatenate((contexts, new_c[added]))
        all_r = np.concatenate((returns, new_r[added]))
        rows = linear_sum_assignment(_squared_distances(all_c, targets))[0]
        added[added] = np.isin(np.arange(int(added.sum())) + n, rows)
        return all_c[rows], all_r[rows], added, True
    if int(added.sum()) < int(below.sum()):
        below = np.zeros(n, dtype=bool)
        below[np.lexsort((rng.random(n), returns))[: int(added.sum())]] = True
    all_c = np.concatenate((new_c[added], contexts[~below]))[:max_size]
    all_r = np.concatenate((new_r[added], returns[~below]))[:max_size]
    return all_c, all_r, added, True


def _noise_scales(returns: np.ndarray, delta: float, min_return: float) -> np.ndarray:
    """``max(delta - R, 0) / (delta - min_return)`` per entry (0 where ``R >= delta``; 1 below
    ``delta`` when ``min_return`` is not below it)."""
    above = np.maximum(_half_gap(delta, returns), 0.0)
    span = float(_half_gap(delta, min_return))
    if span <= 0.0:
        return (above > 0.0).astype(np.float64)
    with np.errstate(over="ignore"):
        return np.minimum(above / span, _MAX_STD)


def buffer_draw(
    buffer: tuple[np.ndarray, np.ndarray],
    delta: float,
    delta_reached: bool,
    min_return: float,
    stds: tuple[np.ndarray, np.ndarray],
    n: int,
    box: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """``n`` success samples ``(n, d)`` for :func:`interpolate`: entries of the buffer plus
    Gaussian noise of standard deviation ``min_std + s * delta_std`` (``stds``), ``s`` growing
    with the entry's gap below ``delta`` (:func:`_noise_scales`).

    Before ``delta`` is reached the entries come from the buffer's upper half, drawn in
    proportion to their return above the entry just below that half (uniformly if all are
    equal); after, every entry once and the rest drawn uniformly. Draws outside ``[0, box]``
    are drawn again up to 10 times, then clipped.
    """
    contexts, returns = buffer
    min_std, delta_std = stds
    scales = _noise_scales(returns, delta, min_return)
    with np.errstate(over="ignore"):
        sigma = np.minimum(min_std[None, :] + scales[:, None] * delta_std[None, :], _MAX_STD)
    if not delta_reached:
        half = len(returns) // 2
        gains = _half_gap(returns[half:], returns[half - 1])
        top = float(gains.max())
        probs = np.full(len(gains), 1.0 / len(gains)) if top <= 0.0 else gains / top
        idx = half + rng.choice(len(gains), n, p=probs / probs.sum())
    else:
        idx = np.concatenate((np.arange(len(returns)), rng.choice(len(returns), n - len(returns))))
    centre, sigma = contexts[idx], sigma[idx]
    draws = centre + sigma * rng.standard_normal(centre.shape)
    for _ in range(_REDRAWS):
        outside = np.flatnonzero(((draws < 0.0) | (draws > box)).any(axis=1))
        if not outside.size:
            break
        draws[outside] = centre[outside] + sigma[outside] * rng.standard_normal(
            (outside.size, centre.shape[1])
        )
    return np.clip(draws, 0.0, box)


def exponent(values: np.ndarray) -> int:
    """The power of two dividing ``values`` so that none exceeds ``2**64`` in magnitude."""
    top = float(np.abs(values).max()) if values.size else 0.0
    return 0 if top <= 2.0**64 else math.frexp(top)[1] - 64
