"""Episode history of the learning-progress teachers and its exact nearest-neighbour search.

Neighbour lookups are deferred: :meth:`EpisodeHistory.add` only appends, and the neighbours of all
episodes added since the last lookup are found together, in a few vectorised calls, the next time
``nn_rewards`` is read (at every mixture fit, on save). One batched query costs well under a
microsecond per point where a query per episode costs about 10 µs of call overhead alone.
"""

from __future__ import annotations

import numpy as np

__all__ = ["EpisodeHistory"]

# Episodes with at most this many earlier episodes get ALP 0 (as the original ALP-GMM does).
MIN_NEIGHBOURS = 6

#: Which of several equidistant earlier episodes is the neighbour.
TIE_RULES = ("latest", "earliest")

# Two candidates whose squared distances (as a k-d tree reports them) differ by less than this
# relative margin are re-ranked with exact distances: a tree's rounding is ~1e-16 relative.
_TIE_RTOL = 1e-9
_TIE_ATOL = 1e-300


def exact_sq_dist(points: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances ``sum_k (p_k - x_k)^2`` of ``points`` ``(m, d)`` to ``x``
    ``(d,)``, summed in dimension order: shape ``(m,)``.

    Every neighbour decision is made on this distance. It uses element-wise operations only, so
    :func:`pairwise_sq_dist` gives bit-identical values for the same pairs.
    """
    diff = points[:, 0] - x[0]
    d2 = diff * diff
    for k in range(1, points.shape[1]):
        diff = points[:, k] - x[k]
        d2 += diff * diff
    return d2


def pairwise_sq_dist(queries: np.ndarray, points: np.ndarray) -> np.ndarray:
    """:func:`exact_sq_dist` of every query ``(q, d)`` to every point ``(m, d)``: ``(q, m)``."""
    d2 = np.subtract(points[None, :, 0], queries[:, 0, None])
    np.multiply(d2, d2, out=d2)
    diff = np.empty_like(d2)
    for k in range(1, points.shape[1]):
        np.subtract(points[None, :, k], queries[:, k, None], out=diff)
        np.multiply(diff, diff, out=diff)
        d2 += diff
    return d2


class EpisodeHistory:
    """Growable arrays of (task, reward, reward of the task's nearest earlier neighbour).

    The nearest neighbour of episode ``i`` is, exactly, the earlier episode ``j < i`` (or one of
    the last ``max_history``) with the smallest :func:`exact_sq_dist` to it; among equidistant
    ones (duplicates are common: clipped samples pile up on the faces and corners of the box) the
    latest by default, the earliest with ``ties="earliest"``;
    with at most :data:`MIN_NEIGHBOURS` - 1 earlier episodes the episode is its own neighbour (ALP
    0). This is a function of the tasks alone, so the search structure is free: a forest of
    scipy ``cKDTree`` over blocks of ``block`` points (binary-counter merging, so at most
    ``log2(n / block) + 1`` trees and O(log n) amortised rebuild work per point) plus exact brute
    force over the newest partial block. Tree answers that are within round-off of a tie are
    re-checked with exact distances. With ``max_history`` the search is brute force over the window.
    """

    def __init__(
        self,
        dim: int,
        *,
        max_history: int | None = None,
        ties: str = "latest",
        block: int = 512,
    ):
        if block < 2:
            raise ValueError(f"block must be at least 2, got {block!r}")
        if ties not in TIE_RULES:
            raise ValueError(f"unknown ties rule {ties!r}; allowed: {', '.join(TIE_RULES)}")
        self.dim = dim
        self.ties = ties
        self.max_history = max_history
        self.block = block
        self.n = 0
        self._resolved = 0  # nn_rewards are known for episodes [0, _resolved)
        self._tasks = np.empty((1024, dim))
        self._rewards = np.empty(1024)
        self._nn_rewards = np.empty(1024)
        # Trees (lo, hi, tree) over consecutive index ranges covering [0, hi of the last).
        self._forest: list[tuple[int, int, object]] = []

    # ------------------------------------------------------------------ storage
    @property
    def tasks(self) -> np.ndarray:
        """(n, dim) tasks in the teacher's working coordinates (read-only view)."""
        v = self._tasks[: self.n]
        v.flags.writeable = False
        return v

    @property
    def rewards(self) -> np.ndarray:
        """(n,) rewards as the teacher sees them (normalised when a reward range is set)."""
        return self._rewards[: self.n]

    @property
    def nn_rewards(self) -> np.ndarray:
        """(n,) reward of each episode's nearest earlier neighbour (its own reward when it had
        fewer than six earlier episodes, so that its ALP is 0)."""
        self.resolve()
        return self._nn_rewards[: self.n]

    @property
    def n_pending(self) -> int:
        """Episodes whose neighbour has not been looked up yet."""
        return self.n - self._resolved

    def _grow(self) -> None:
        cap = 2 * self._tasks.shape[0]
        for name in ("_tasks", "_rewards", "_nn_rewards"):
            old = getattr(self, name)
            new = np.empty((cap, *old.shape[1:]))
            new[: self.n] = old[: self.n]
            setattr(self, name, new)

    def add(self, task: np.ndarray, reward: float) -> None:
        """Append an episode (task in working coordinates, shape ``(dim,)``)."""
        if self.n == self._tasks.shape[0]:
            self._grow()
        self._tasks[self.n] = task
        self._rewards[self.n] = reward
        self.n += 1

    # ------------------------------------------------------------------ search
    def resolve(self) -> None:
        """Find the neighbours of every pending episode."""
        while self._resolved < self.n:
            a = self._resolved
            b, nearest = self._lookup(a)
            has = nearest >= 0
            self._nn_rewards[a:b] = np.where(
                has, self._rewards[np.where(has, nearest, np.arange(a, b))], self._rewards[a:b]
            )
            self._resolved = b

    def nearest_indices(self) -> np.ndarray:
        """(n,) index of each episode's nearest earlier neighbour, -1 where it has none.

        Recomputed from scratch (for tests and diagnostics; the history only keeps rewards).
        """
        out = np.full(self.n, -1, dtype=np.int64)
        a = 0
        while a < self.n:
            b, out[a:b] = self._lookup(a)
            a = b
        return out

    def _lookup(self, a: int) -> tuple[int, np.ndarray]:
        """``(b, nearest)``: neighbours (-1: none) of the next segment ``[a, b)`` of episodes."""
        if self.max_history is None:
            # One block at a time, so the forest only ever holds episodes earlier than a.
            base = (a // self.block) * self.block
            b = min(self.n, base + self.block)
            self._sync_forest(base)
            return b, self._nearest_forest(a, b, base)
        # Bound the (rows x window) distance matrix to about 1M entries.
        rows = max(1, min(256, (1 << 20) // (self.max_history + 256)))
        b = min(self.n, a + rows)
        return b, self._nearest_window(a, b)

    def _sync_forest(self, hi: int) -> None:
        """Make the forest cover exactly ``[0, hi)`` (``hi`` a multiple of ``block``).

        The trees are the binary decomposition of ``hi / block`` blocks, largest first; trees that
        already match are kept, so adding one block merges the trailing equal-sized trees.
        """
        wanted, lo, blocks = [], 0, hi // self.block
        for bit in range(blocks.bit_length() - 1, -1, -1):
            if blocks >> bit & 1:
                size = self.block << bit
                wanted.append((lo, lo + size))
                lo += size
        keep = 0
        while (
            keep < min(len(wanted), len(self._forest))
            and self._forest[keep][:2] == wanted[keep]
        ):
            keep += 1
        if keep == len(wanted) == len(self._forest):
            return
        from scipy.spatial import cKDTree

        self._forest = self._forest[:keep] + [
            (lo, hi_, cKDTree(self._tasks[lo:hi_].copy())) for lo, hi_ in wanted[keep:]
        ]

    def _nearest_forest(self, a: int, b: int, base: int) -> np.ndarray:
        """Neighbours of episodes ``[a, b)`` among all earlier ones, the forest covering
        ``[0, base)`` and brute force the rest (``base <= a < b <= base + block``)."""
        out = np.full(b - a, -1, dtype=np.int64)
        first = max(a, MIN_NEIGHBOURS)
        if first >= b:
            return out
        queries = self._tasks[first:b]
        nq = b - first
        cand_d2, cand_idx = [], []
        for lo, _, tree in self._forest:  # every tree holds >= block >= 2 points: k=2 is defined
            dist, idx = tree.query(queries, k=2)
            cand_d2.append(dist * dist)
            cand_idx.append(idx + lo)
        # Brute force over [base, i) for query i: a (queries x points) matrix, later points masked.
        d2 = pairwise_sq_dist(queries, self._tasks[base:b])
        # Query first + r may only see the columns before first - base + r.
        d2[np.arange(b - base)[None, :] >= (first - base + np.arange(nq))[:, None]] = np.inf
        near = np.argmin(d2, axis=1)
        rows = np.arange(nq)
        near_d2 = d2[rows, near]
        d2[rows, near] = np.inf
        cand_d2 += [near_d2[:, None], d2.min(axis=1)[:, None]]
        d2[rows, near] = near_d2
        # The runner-up's index is never needed: a row whose runner-up is that close is re-ranked.
        cand_idx += [(near + base)[:, None], np.full((nq, 1), -1, dtype=np.int64)]
        all_d2 = np.concatenate(cand_d2, axis=1)
        all_idx = np.concatenate(cand_idx, axis=1)
        order = np.argsort(all_d2, axis=1, kind="stable")[:, :2]
        best_d2 = np.take_along_axis(all_d2, order[:, :1], axis=1)[:, 0]
        second = np.take_along_axis(all_d2, order[:, 1:2], axis=1)[:, 0]
        out[first - a :] = np.take_along_axis(all_idx, order[:, :1], axis=1)[:, 0]
        unclear = np.flatnonzero(second <= best_d2 * (1.0 + _TIE_RTOL) + _TIE_ATOL)
        for r in unclear:
            out[first - a + r] = self._nearest_exact(first + r, base, float(best_d2[r]), d2[r])
        return out

    def _nearest_exact(self, i: int, base: int, best_d2: float, tail_d2: np.ndarray) -> int:
        """Episode ``i``'s neighbour among all candidates within round-off of ``best_d2``, ranked
        by exact distance, then by the tie rule."""
        radius2 = best_d2 * (1.0 + 4 * _TIE_RTOL) + 4 * _TIE_ATOL
        x = self._tasks[i]
        cands = [base + np.flatnonzero(tail_d2 <= radius2)]
        for lo, _, tree in self._forest:
            hits = tree.query_ball_point(x, np.sqrt(radius2) * (1.0 + _TIE_RTOL))
            cands.append(lo + np.asarray(hits, dtype=np.int64))
        idx = np.concatenate(cands)
        d2 = exact_sq_dist(self._tasks[idx], x)
        tied = idx[d2 == d2.min()]
        return int(tied.max() if self.ties == "latest" else tied.min())

    def _nearest_window(self, a: int, b: int) -> np.ndarray:
        """Neighbours of episodes ``[a, b)`` among each one's last ``max_history`` predecessors."""
        w = self.max_history
        out = np.full(b - a, -1, dtype=np.int64)
        rows = np.arange(a, b)
        ok = np.minimum(rows, w) >= MIN_NEIGHBOURS
        if not ok.any():
            return out
        lo = max(0, a - w)
        d2 = pairwise_sq_dist(self._tasks[a:b], self._tasks[lo:b])
        cols = np.arange(lo, b)[None, :]
        d2[(cols >= rows[:, None]) | (cols < rows[:, None] - w)] = np.inf
        # argmin returns the first minimum: the earliest of equidistant episodes.
        if self.ties == "earliest":
            out[ok] = lo + np.argmin(d2[ok], axis=1)
        else:
            out[ok] = b - 1 - np.argmin(d2[ok][:, ::-1], axis=1)
        return out

    # ------------------------------------------------------------------ state
    def arrays(self) -> dict[str, np.ndarray]:
        self.resolve()
        return {
            "tasks": self._tasks[: self.n].copy(),
            "rewards": self._rewards[: self.n].copy(),
            "nn_rewards": self._nn_rewards[: self.n].copy(),
        }

    def set_arrays(self, tasks: np.ndarray, rewards: np.ndarray, nn_rewards: np.ndarray) -> None:
        tasks = np.asarray(tasks, dtype=np.float64)
        n = tasks.shape[0]
        if (
            tasks.ndim != 2
            or tasks.shape != (n, self.dim)
            or np.shape(rewards) != (n,)
            or np.shape(nn_rewards) != (n,)
        ):
            raise ValueError(
                f"history arrays have inconsistent shapes: tasks {tasks.shape}, rewards "
                f"{np.shape(rewards)}, nn_rewards {np.shape(nn_rewards)} (expected (n, {self.dim}))"
            )
        cap = max(1024, 1 << max(0, int(n - 1).bit_length()))
        self._tasks = np.empty((cap, self.dim))
        self._rewards = np.empty(cap)
        self._nn_rewards = np.empty(cap)
        self._tasks[:n] = tasks
        self._rewards[:n] = rewards
        self._nn_rewards[:n] = nn_rewards
        self.n = self._resolved = n
        self._forest = []
