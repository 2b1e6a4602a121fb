"""Per-region episode memory (``memory="grid"``): one FIFO buffer per cell of a fixed grid.

The paper's discussion proposes to replace ALP-GMM's single reward history by "several smaller
buffers that are designated for distinct parts of the parameter space", so that the teacher
remembers how much progress was made in one area until it samples there again.
:class:`RegionHistory` splits the task box into ``cells ** d`` equal boxes; the nearest earlier
neighbour of an episode is looked for among the earlier episodes of its own cell only: the last
``region_history`` of them (all with ``None``) that are also among the last ``max_history``
episodes overall (all with ``None``). Distances and tie rules are those of
:class:`~spalp.teachers._history.EpisodeHistory`, so the result is exact, deterministic, and a
function of the tasks alone (it does not matter when lookups run, nor whether the teacher was
saved and loaded in between). An episode whose cell holds fewer than
:data:`~spalp.teachers._history.MIN_NEIGHBOURS` such earlier episodes is its own neighbour
(ALP 0), like the first episodes of the global memory.
"""

from __future__ import annotations

import numpy as np

from spalp.teachers._history import MIN_NEIGHBOURS, EpisodeHistory, rowwise_sq_dist

__all__ = ["RegionHistory", "nearest_in_ranges"]

# (query, candidate) pairs of one batch of the windowed search.
_PAIRS = 1 << 18


def nearest_in_ranges(
    points: np.ndarray, rows: np.ndarray, lo: np.ndarray, ties: str
) -> np.ndarray:
    """Per query ``r = rows[q]``, the point of ``points[lo[q]:r]`` nearest to ``points[r]``
    (exact squared distances, the tie rule among equidistant ones), or -1 where that range holds
    fewer than ``MIN_NEIGHBOURS`` points.

    Only the (query, candidate) pairs of each range are computed, in chunks of about
    ``_PAIRS`` pairs, so queries of many small cells cost what their own windows cost.
    """
    out = np.full(len(rows), -1, dtype=np.int64)
    counts = rows - lo
    ok = np.flatnonzero(counts >= MIN_NEIGHBOURS)
    ends = np.cumsum(counts[ok])
    start = 0
    while start < len(ok):
        before = int(ends[start] - counts[ok[start]])
        end = max(start + 1, int(np.searchsorted(ends, before + _PAIRS, side="right")))
        q = ok[start:end]
        out[q] = _nearest_pairs(points, rows[q], lo[q], ties)
        start = end
    return out


def _nearest_pairs(points: np.ndarray, rows: np.ndarray, lo: np.ndarray, ties: str) -> np.ndarray:
    """:func:`nearest_in_ranges` for queries whose ranges are all non-empty, pair by pair."""
    counts = rows - lo
    seg = np.cumsum(counts) - counts  # where each query's pairs start
    query = np.repeat(np.arange(len(rows)), counts)
    cand = np.arange(int(counts.sum())) - seg[query] + lo[query]
    d2 = rowwise_sq_dist(points[cand], points[rows[query]])  # the same values as exact_sq_dist
    tied = d2 == np.minimum.reduceat(d2, seg)[query]
    if ties == "earliest":
        return np.minimum.reduceat(np.where(tied, cand, np.iinfo(np.int64).max), seg)
    return np.maximum.reduceat(np.where(tied, cand, -1), seg)


class _Region:
    """The episodes of one cell: their global indices, increasing, and an exact search over
    their tasks (an :class:`EpisodeHistory` of the cell alone, rewards unused)."""

    def __init__(self, dim: int, ties: str):
        self.history = EpisodeHistory(dim, ties=ties, capacity=16)
        self._index = np.empty(16, dtype=np.int64)

    @property
    def n(self) -> int:
        return self.history.n

    @property
    def index(self) -> np.ndarray:
        """(n,) global index of each of the cell's episodes."""
        return self._index[: self.history.n]

    def extend(self, index: np.ndarray, tasks: np.ndarray) -> None:
        n, m = self.history.n, len(index)
        if n + m > len(self._index):
            grown = np.empty(max(2 * len(self._index), n + m), dtype=np.int64)
            grown[:n] = self._index[:n]
            self._index = grown
        self._index[n : n + m] = index
        self.history.extend(tasks, np.zeros(m))

    def nearest_unbounded(self, la: int) -> np.ndarray:
        """Local neighbours (-1: none) of the cell's episodes ``[la, n)`` among all earlier ones:
        the exact forest search of :class:`EpisodeHistory`, one block at a time."""
        out = np.empty(self.n - la, dtype=np.int64)
        a = la
        while a < self.n:
            b, nearest = self.history._lookup(a)
            out[a - la : b - la] = nearest
            a = b
        return out


class RegionHistory(EpisodeHistory):
    """An :class:`EpisodeHistory` whose neighbours are looked up in the task's own grid cell.

    Parameters
    ----------
    dim: task dimensions.
    low, high: ``(dim,)`` the working box (unit cube, or task bounds in raw units); cell ``j`` of
        dimension ``k`` holds the tasks with ``floor(cells * (x_k - low_k) / (high_k - low_k))
        == j`` (the upper face belongs to the last cell).
    cells: cells per dimension.
    region_history: capacity of each cell's FIFO (``None``: unbounded).
    max_history: the global FIFO: only the last ``max_history`` episodes are candidates.
    ties: ``"latest"`` or ``"earliest"`` of equidistant candidates.

    Episodes are sorted into cells lazily, at the next lookup (``update`` only appends); tasks,
    rewards and neighbour rewards are stored and saved exactly like the global memory's.
    """

    def __init__(
        self,
        dim: int,
        *,
        low: np.ndarray,
        high: np.ndarray,
        cells: int,
        region_history: int | None = None,
        max_history: int | None = None,
        ties: str = "latest",
        block: int = 512,
    ):
        super().__init__(dim, max_history=max_history, ties=ties, block=block)
        self.low = np.array(low, dtype=np.float64)
        self.width = np.array(high, dtype=np.float64) - self.low
        self.cells = int(cells)
        self.region_history = region_history
        self._reset_regions()

    def _reset_regions(self) -> None:
        self._regions: list[_Region] = []
        self._region_ids: dict[bytes, int] = {}
        self._rid = np.empty(self._tasks.shape[0], dtype=np.int64)  # cell of each episode
        self._assigned = 0  # episodes [0, _assigned) are sorted into their cells

    def cell_of(self, tasks: np.ndarray) -> np.ndarray:
        """``(m, dim)`` int64 cell coordinates of working-coordinate tasks ``(m, dim)``."""
        u = (tasks - self.low) / self.width
        return np.clip(np.floor(u * self.cells), 0, self.cells - 1).astype(np.int64)

    @property
    def n_regions(self) -> int:
        """Cells holding at least one sorted episode (or that did before a truncation)."""
        return len(self._regions)

    def _grow(self) -> None:
        super()._grow()
        rid = np.empty(self._tasks.shape[0], dtype=np.int64)
        rid[: self._assigned] = self._rid[: self._assigned]
        self._rid = rid

    def _assign(self, b: int) -> None:
        """Sort the episodes ``[_assigned, b)`` into their cells, in episode order."""
        a = self._assigned
        if a >= b:
            return
        cells = np.ascontiguousarray(self.cell_of(self._tasks[a:b]))
        keys = cells.view(np.dtype((np.void, cells.itemsize * self.dim))).ravel()
        unique, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
        order = np.argsort(inverse.ravel(), kind="stable")
        for key, members in zip(unique, np.split(order, np.cumsum(counts)[:-1]), strict=True):
            rid = self._region_ids.setdefault(key.tobytes(), len(self._regions))
            if rid == len(self._regions):
                self._regions.append(_Region(self.dim, self.ties))
            self._regions[rid].extend(a + members, self._tasks[a + members])
            self._rid[a + members] = rid
        self._assigned = b

    def _lookup(self, a: int) -> tuple[int, np.ndarray]:
        """Neighbours (-1: none) of the episodes ``[a, n)``, each in its own cell: large cells
        of an unbounded memory by their own forest, all others in one batched brute force."""
        b = self.n
        self._assign(b)
        out = np.full(b - a, -1, dtype=np.int64)
        bounded = self.max_history is not None or self.region_history is not None
        batch: list[tuple[_Region, int]] = []
        for rid in np.unique(self._rid[a:b]).tolist():
            region = self._regions[rid]
            la = int(np.searchsorted(region.index, a))
            if bounded or region.n <= self.block:
                batch.append((region, la))
                continue
            local = region.nearest_unbounded(la)
            found = local >= 0
            nearest = region.index[np.where(found, local, 0)]
            out[region.index[la:] - a] = np.where(found, nearest, -1)
        if batch:
            self._nearest_batched(batch, a, out)
        return b, out

    def _nearest_batched(self, batch: list[tuple[_Region, int]], a: int, out: np.ndarray) -> None:
        """Neighbours of the episodes ``[la, n)`` of each ``(region, la)`` of ``batch``, written
        into ``out`` (global indices, offset ``a``): the cells' candidate windows are laid end to
        end, so one :func:`nearest_in_ranges` serves them all."""
        index, rows, lows = [], [], []
        offset = 0
        for region, la in batch:
            local = np.arange(la, region.n)
            low = self._window_lo(region, la, local)
            w0 = int(low[0])  # the window's first candidate (lo is non-decreasing)
            index.append(region.index[w0:])
            rows.append(local + (offset - w0))
            lows.append(low + (offset - w0))
            offset += region.n - w0
        glob = np.concatenate(index)
        queries = np.concatenate(rows)
        pos = nearest_in_ranges(self._tasks[glob], queries, np.concatenate(lows), self.ties)
        found = pos >= 0
        out[glob[queries] - a] = np.where(found, glob[np.where(found, pos, 0)], -1)

    def _window_lo(self, region: _Region, la: int, local: np.ndarray) -> np.ndarray:
        """First local candidate of each of the cell's episodes ``local`` (from ``la``): the
        last ``region_history`` of the cell, among the last ``max_history`` overall."""
        lo = np.zeros_like(local)
        if self.region_history is not None:
            lo = np.maximum(lo, local - self.region_history)
        if self.max_history is not None:
            lo = np.maximum(lo, np.searchsorted(region.index, region.index[la:] - self.max_history))
        return lo

    def truncate(self, n: int) -> None:
        super().truncate(n)
        if self._assigned > n:
            for rid in np.unique(self._rid[n : self._assigned]):
                region = self._regions[int(rid)]
                region.history.truncate(int(np.searchsorted(region.index, n)))
            self._assigned = n

    def set_arrays(self, tasks: np.ndarray, rewards: np.ndarray, nn_rewards: np.ndarray) -> None:
        super().set_arrays(tasks, rewards, nn_rewards)
        self._reset_regions()  # cells are found again, lazily, from the tasks
