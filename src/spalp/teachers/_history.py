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


def rowwise_sq_dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`exact_sq_dist` of row ``r`` of ``a`` to row ``r`` of ``b`` (both ``(m, d)``): the
    same element-wise operations in the same order, so bit-identical values: shape ``(m,)``."""
    diff = a[:, 0] - b[:, 0]
    d2 = diff * diff
    for k in range(1, a.shape[1]):
        diff = a[:, k] - b[:, k]
        d2 += diff * diff
    return d2


class _DistinctTree:
    """A k-d tree over the *distinct* tasks of the episodes ``[lo, hi)``.

    Equal tasks are at equal :func:`exact_sq_dist` from any query (``-0.0`` and ``0.0`` too), so a
    group of duplicates is one point whose representative is the group's latest (or earliest, by
    the tie rule) episode: repeated tasks cost nothing in the search.
    """

    def __init__(self, tasks: np.ndarray, lo: int, ties: str):
        from scipy.spatial import cKDTree

        m, d = tasks.shape
        points = tasks + 0.0  # a contiguous copy, -0.0 turned into 0.0: equal values, equal bytes
        keys = points.view(np.dtype((np.void, points.dtype.itemsize * d))).ravel()
        if ties == "latest":
            _, rev = np.unique(keys[::-1], return_index=True)
            rep = m - 1 - rev
        else:
            _, rep = np.unique(keys, return_index=True)
        self.lo, self.hi = lo, lo + m
        self.rep = (lo + rep).astype(np.int64)
        self.tree = cKDTree(points[rep])

    def nearest(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per query: exact squared distance and representative episode of the tree's nearest
        distinct point (by the tree's distance), and the tree's squared distance of the runner-up
        (``inf`` if the tree holds one point)."""
        dist, idx = self.tree.query(queries, k=2)
        first = idx[:, 0]
        d2 = rowwise_sq_dist(self.tree.data[first], queries)
        return d2, self.rep[first], dist[:, 1] * dist[:, 1]

    def within(self, x: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact squared distances and representatives of the distinct points within ``radius``
        of ``x`` by the tree's distance."""
        hits = np.asarray(self.tree.query_ball_point(x, radius), dtype=np.int64)
        return exact_sq_dist(self.tree.data[hits], x), self.rep[hits]


class _Tail:
    """Exact brute force over the episodes ``[base, b)`` not yet in the forest, for the queries
    ``base + offset + r`` (each one sees only the tail episodes before it).

    Squared distances are finite (see :class:`EpisodeHistory`), so ``inf`` marks the episodes a
    query may not see.
    """

    def __init__(self, queries: np.ndarray, points: np.ndarray, base: int, offset: int, ties: str):
        nq, m = len(queries), len(points)
        self.base, self.offset = base, offset
        self.d2 = pairwise_sq_dist(queries, points)
        self.d2[np.arange(m)[None, :] >= (offset + np.arange(nq))[:, None]] = np.inf
        best = self.d2.min(axis=1)
        # argmin returns the first minimum: of the reversed columns, the latest one.
        if ties == "latest":
            pick = m - 1 - np.argmin(self.d2[:, ::-1], axis=1)
        else:
            pick = np.argmin(self.d2, axis=1)
        found = best < np.inf
        #: (nq,) exact squared distance of the best tail episode (``inf`` if none) and its index.
        self.best = best
        self.pick = np.where(found, base + pick, -1)

    def row(self, r: int) -> tuple[np.ndarray, np.ndarray]:
        """Exact squared distances and indices of every tail episode query ``r`` may see."""
        seen = self.offset + r
        return self.d2[r, :seen], self.base + np.arange(seen)


class EpisodeHistory:
    """Growable arrays of (task, reward, reward of the task's nearest earlier neighbour).

    The nearest neighbour of episode ``i`` is, exactly, the earlier episode ``j < i`` (or one of
    the last ``max_history``) with the smallest :func:`exact_sq_dist` to it; among equidistant
    ones (duplicates are common: clipped samples pile up on the faces and corners of the box) the
    latest by default, the earliest with ``ties="earliest"``;
    with at most :data:`MIN_NEIGHBOURS` - 1 earlier episodes the episode is its own neighbour (ALP
    0). This is a function of the tasks alone, so the search structure is free: a forest of
    scipy ``cKDTree`` over the distinct tasks of blocks of ``block`` episodes (binary-counter
    merging, so at most ``log2(n / block) + 1`` trees and O(log n) amortised rebuild work per
    point), each distinct task standing for its latest (or earliest) episode in the block, plus
    exact brute force over the newest partial block. Repeated tasks therefore cost no more than
    distinct ones. Only where a tree's runner-up is within round-off of the best are the candidates
    re-ranked one by one with exact distances (equidistant *distinct* tasks: rare). With
    ``max_history`` the search is brute force over the window.

    Squared distances must be finite (coordinates within about 1e150): the teachers work in the
    unit cube, or in raw task units bounded by ``ALPGMM``.
    """

    def __init__(
        self,
        dim: int,
        *,
        max_history: int | None = None,
        ties: str = "latest",
        block: int = 512,
        capacity: int = 1024,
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
        capacity = max(1, int(capacity))  # initial rows; doubled whenever full
        self._tasks = np.empty((capacity, dim))
        self._rewards = np.empty(capacity)
        self._nn_rewards = np.empty(capacity)
        # Trees over consecutive index ranges covering [0, hi of the last).
        self._forest: list[_DistinctTree] = []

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

    def extend(self, tasks: np.ndarray, rewards: np.ndarray) -> None:
        """Append episodes: ``tasks`` ``(m, dim)`` in working coordinates, ``rewards`` ``(m,)``."""
        m = len(tasks)
        while self.n + m > self._tasks.shape[0]:
            self._grow()
        self._tasks[self.n : self.n + m] = tasks
        self._rewards[self.n : self.n + m] = rewards
        self.n += m

    def truncate(self, n: int) -> None:
        """Forget the episodes from ``n`` on (the last ones added); used to undo a failed update."""
        if not 0 <= n <= self.n:
            raise ValueError(f"cannot truncate a history of {self.n} episodes to {n}")
        self.n = n
        self._resolved = min(self._resolved, n)
        self._forest = [t for t in self._forest if t.hi <= n]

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
            and (self._forest[keep].lo, self._forest[keep].hi) == wanted[keep]
        ):
            keep += 1
        if keep == len(wanted) == len(self._forest):
            return
        self._forest = self._forest[:keep] + [
            _DistinctTree(self._tasks[lo:hi_], lo, self.ties) for lo, hi_ in wanted[keep:]
        ]

    def _nearest_forest(self, a: int, b: int, base: int) -> np.ndarray:
        """Neighbours of episodes ``[a, b)`` among all earlier ones, the forest covering
        ``[0, base)`` and exact brute force the rest (``base <= a < b <= base + block``).

        Per query, each tree offers its nearest distinct point (exact distance computed here) and
        the tree distance of its runner-up; the tail offers its exact best. Where no runner-up is
        within round-off of the overall best, the best is exact and its only holders are those
        candidates, so the tie rule picks among them directly; other rows are re-ranked exactly.
        """
        out = np.full(b - a, -1, dtype=np.int64)
        first = max(a, MIN_NEIGHBOURS)
        if first >= b:
            return out
        queries = self._tasks[first:b]
        tail = _Tail(queries, self._tasks[base:b], base, first - base, self.ties)
        cand_d2, cand_idx, runner_up = [tail.best], [tail.pick], []
        for tree in self._forest:
            d2, rep, second = tree.nearest(queries)
            cand_d2.append(d2)
            cand_idx.append(rep)
            runner_up.append(second)
        all_d2, all_idx = np.stack(cand_d2), np.stack(cand_idx)
        best = all_d2.min(axis=0)
        holds = (all_d2 == best) & (all_idx >= 0)
        if self.ties == "latest":
            out[first - a :] = np.where(holds, all_idx, -1).max(axis=0)
        else:
            out[first - a :] = np.where(holds, all_idx, np.iinfo(np.int64).max).min(axis=0)
        if runner_up:
            # Other points of a tree are at least as far as its runner-up by the tree's own
            # (rounded) distance: only where that is clear of the best is the answer settled.
            limit = best * (1.0 + _TIE_RTOL) + _TIE_ATOL
            unclear = np.flatnonzero((np.stack(runner_up) <= limit).any(axis=0))
            for r in unclear:
                out[first - a + r] = self._nearest_exact(first + r, float(best[r]), tail, r)
        return out

    def _nearest_exact(self, i: int, best_d2: float, tail: _Tail, row: int) -> int:
        """Episode ``i``'s neighbour among all candidates within round-off of ``best_d2``, ranked
        by exact distance, then by the tie rule."""
        radius2 = best_d2 * (1.0 + 4 * _TIE_RTOL) + 4 * _TIE_ATOL
        x = self._tasks[i]
        d2_parts, idx_parts = [], []
        for tree in self._forest:
            d2, idx = tree.within(x, np.sqrt(radius2) * (1.0 + _TIE_RTOL))
            d2_parts.append(d2)
            idx_parts.append(idx)
        d2, idx = tail.row(row)
        d2_parts.append(d2)
        idx_parts.append(idx)
        d2 = np.concatenate(d2_parts)
        idx = np.concatenate(idx_parts)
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
