"""The tree of boxes behind :class:`spalp.teachers.RIAC`: regions, their pair buffers, routing and
the state arrays (with every check a loaded state needs).

Coordinates are those of the unit cube of the task space. Node 0 is the root (the whole cube).
Splitting node ``p`` along dimension ``dim`` at ``threshold`` appends its two children at the next
free indices ``c`` (lower child, ``x[dim] <= threshold``) and ``c + 1`` (upper child,
``x[dim] > threshold``), so the tree is a partition: every task has exactly one root-to-leaf
path. Each node keeps its own FIFO of the latest (task, reward) pairs that fell inside it (at most
``capacity``), inner nodes included.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PairBuffer", "RegionTree", "TreeUndo"]

_MIN_ROOM = 16


class PairBuffer:
    """FIFO of ``(task, reward)`` pairs, oldest first, holding at most ``capacity`` pairs.

    The live pairs are the rows ``start:end`` of two arrays that grow by doubling; appending
    never writes over a live row and moving them allocates new arrays, so an earlier
    ``(tasks, rewards, start, end)`` snapshot stays valid (see :class:`TreeUndo`).
    """

    __slots__ = ("_end", "_rewards", "_start", "_tasks", "capacity")

    def __init__(self, dim: int, capacity: int):
        self.capacity = capacity
        self._tasks = np.empty((0, dim))
        self._rewards = np.empty(0)
        self._start = self._end = 0

    def __len__(self) -> int:
        return self._end - self._start

    @property
    def tasks(self) -> np.ndarray:
        """float64 ``(n, d)`` view of the live tasks, oldest first (do not modify)."""
        return self._tasks[self._start : self._end]

    @property
    def rewards(self) -> np.ndarray:
        """float64 ``(n,)`` view of the live rewards, oldest first (do not modify)."""
        return self._rewards[self._start : self._end]

    def append(self, task: np.ndarray, reward: float) -> None:
        """Add a pair; the oldest one leaves when more than ``capacity`` are held."""
        if self._end == len(self._rewards):
            self._move(len(self) + 1)
        self._tasks[self._end] = task
        self._rewards[self._end] = reward
        self._end += 1
        if self._end - self._start > self.capacity:
            self._start += 1

    def drop_oldest(self, count: int) -> None:
        """Forget the ``count`` oldest pairs (all of them if fewer are held)."""
        self._start = min(self._start + count, self._end)

    def assign(self, tasks: np.ndarray, rewards: np.ndarray) -> None:
        """Hold exactly these pairs (copied), oldest first; at most ``capacity`` of them."""
        n = len(rewards)
        self._tasks = np.empty((max(n, _MIN_ROOM), tasks.shape[1]))
        self._rewards = np.empty(max(n, _MIN_ROOM))
        self._tasks[:n] = tasks
        self._rewards[:n] = rewards
        self._start, self._end = 0, n

    def _move(self, need: int) -> None:
        """Copy the live pairs to the front of new arrays with room for at least ``need``."""
        n = len(self)
        size = max(_MIN_ROOM, 2 * need)
        tasks, rewards = np.empty((size, self._tasks.shape[1])), np.empty(size)
        tasks[:n] = self.tasks
        rewards[:n] = self.rewards
        self._tasks, self._rewards, self._start, self._end = tasks, rewards, 0, n

    def snapshot(self) -> tuple[np.ndarray, np.ndarray, int, int]:
        return self._tasks, self._rewards, self._start, self._end

    def restore(self, snap: tuple[np.ndarray, np.ndarray, int, int]) -> None:
        self._tasks, self._rewards, self._start, self._end = snap


@dataclass
class TreeUndo:
    """What one update may change, to put it back if the update raises."""

    n_nodes: int
    leaves: np.ndarray
    path: list[int]
    buffers: list[tuple[np.ndarray, np.ndarray, int, int]]
    alps: list[float]


class RegionTree:
    """Axis-aligned boxes of the unit cube in a binary tree, each with a :class:`PairBuffer`.

    Attributes (one entry per node)
    ----------
    parent: index of the parent (-1 for the root).
    split_dim: dimension the node was split along, -1 for a leaf.
    threshold: where it was split (NaN for a leaf); its children are ``child[i]`` and
        ``child[i] + 1``.
    low, high: float64 ``(d,)`` corners of the node's box.
    buffers: the node's latest pairs.
    alps: float64 (at least ``n_nodes`` entries): each node's ALP, set by the teacher.
    leaves: int64 indices of the leaves, in node order.
    """

    def __init__(self, dim: int, capacity: int):
        self.dim, self.capacity = dim, capacity
        self.parent: list[int] = []
        self.split_dim: list[int] = []
        self.threshold: list[float] = []
        self.child: list[int] = []
        self.low: list[np.ndarray] = []
        self.high: list[np.ndarray] = []
        self.buffers: list[PairBuffer] = []
        self.alps = np.zeros(_MIN_ROOM)
        self._add_node(-1, np.zeros(dim), np.ones(dim))
        self.leaves = np.zeros(1, dtype=np.int64)

    @property
    def n_nodes(self) -> int:
        return len(self.parent)

    def _add_node(self, parent: int, low: np.ndarray, high: np.ndarray) -> int:
        index = self.n_nodes
        self.parent.append(parent)
        self.split_dim.append(-1)
        self.threshold.append(float("nan"))
        self.child.append(-1)
        self.low.append(low)
        self.high.append(high)
        self.buffers.append(PairBuffer(self.dim, self.capacity))
        if index == len(self.alps):
            self.alps = np.concatenate([self.alps, np.zeros(len(self.alps))])
        self.alps[index] = 0.0
        return index

    def route(self, x: np.ndarray) -> list[int]:
        """Root-to-leaf path of nodes whose box holds the unit task ``x`` (shape ``(d,)``)."""
        node, path = 0, [0]
        split_dim, threshold, child = self.split_dim, self.threshold, self.child
        while split_dim[node] >= 0:
            node = child[node] + (0 if x[split_dim[node]] <= threshold[node] else 1)
            path.append(node)
        return path

    def split(self, node: int, dim: int, threshold: float, in_lower: np.ndarray) -> int:
        """Split the leaf ``node``; its pairs go to the lower child where ``in_lower`` (bool
        ``(n,)``) holds, to the upper one otherwise. Returns the lower child's index."""
        low, high = self.low[node], self.high[node]
        mid_high, mid_low = high.copy(), low.copy()
        mid_high[dim] = threshold
        mid_low[dim] = threshold
        lower = self._add_node(node, low, mid_high)
        upper = self._add_node(node, mid_low, high)
        tasks, rewards = self.buffers[node].tasks, self.buffers[node].rewards
        self.buffers[lower].assign(tasks[in_lower], rewards[in_lower])
        self.buffers[upper].assign(tasks[~in_lower], rewards[~in_lower])
        self.split_dim[node], self.threshold[node], self.child[node] = dim, threshold, lower
        self.leaves = np.flatnonzero(np.array(self.split_dim) < 0)
        return lower

    # ------------------------------------------------------------------ undo
    def undo_point(self, path: list[int]) -> TreeUndo:
        return TreeUndo(
            self.n_nodes,
            self.leaves,
            path,
            [self.buffers[i].snapshot() for i in path],
            [float(self.alps[i]) for i in path],
        )

    def undo(self, point: TreeUndo) -> None:
        """Forget every change since :meth:`undo_point` (nodes added, splits, pairs, ALPs)."""
        n = point.n_nodes
        for name in ("parent", "split_dim", "threshold", "child", "low", "high", "buffers"):
            del getattr(self, name)[n:]
        self.alps[n:] = 0.0
        for node in range(n):
            if self.child[node] >= n:
                self.split_dim[node], self.threshold[node], self.child[node] = -1, np.nan, -1
        self.leaves = point.leaves
        for node, snap, alp in zip(point.path, point.buffers, point.alps, strict=True):
            self.buffers[node].restore(snap)
            self.alps[node] = alp

    # ------------------------------------------------------------------ state
    def arrays(self) -> dict[str, np.ndarray]:
        """The tree as plain arrays (see :meth:`from_arrays` for the layout)."""
        counts = np.array([len(b) for b in self.buffers], dtype=np.int64)
        return {
            "parents": np.array(self.parent, dtype=np.int64),
            "split_dims": np.array(self.split_dim, dtype=np.int64),
            "thresholds": np.array(self.threshold, dtype=np.float64),
            "pair_counts": counts,
            "pair_tasks": np.concatenate([b.tasks for b in self.buffers]).reshape(-1, self.dim),
            "pair_rewards": np.concatenate([b.rewards for b in self.buffers]),
        }

    @classmethod
    def from_arrays(
        cls,
        dim: int,
        capacity: int,
        min_side: float,
        structure: tuple[np.ndarray, np.ndarray, np.ndarray],
        pairs: tuple[np.ndarray, np.ndarray, np.ndarray],
    ) -> RegionTree:
        """Rebuild a tree from ``structure = (parents, split_dims, thresholds)`` (one entry per
        node: int64, int64, float64 with NaN at the leaves) and ``pairs = (pair_counts,
        pair_tasks, pair_rewards)`` (int64 per node; float64 ``(total, d)`` unit-cube tasks and
        ``(total,)`` rewards, node after node, oldest first).

        Raises ``ValueError`` naming the array when the tree could not have been grown by
        splits whose sides are all at least ``min_side``, or a pair lies outside its node.
        """
        parents, split_dims, thresholds = structure
        _check_structure(dim, parents, split_dims, thresholds)
        tree = cls(dim, capacity)
        for first in range(1, len(parents), 2):
            node = int(parents[first])
            d, t = int(split_dims[node]), float(thresholds[node])
            low, high = tree.low[node], tree.high[node]
            if not (t - low[d] >= min_side and high[d] - t >= min_side):
                raise ValueError(
                    f"array 'thresholds': node {node} is split at {t!r} along dimension {d}, "
                    f"closer than min_dims_range_ratio = {min_side!r} to its box "
                    f"[{low[d]!r}, {high[d]!r}]"
                )
            tree.split(node, d, t, np.zeros(0, dtype=bool))
        tree._assign_pairs(*pairs)
        return tree

    def _assign_pairs(self, counts: np.ndarray, tasks: np.ndarray, rewards: np.ndarray) -> None:
        if counts.shape != (self.n_nodes,) or (counts < 0).any() or (counts > self.capacity).any():
            raise ValueError(
                f"array 'pair_counts' must hold {self.n_nodes} counts in [0, {self.capacity}] "
                f"(one per node), got {counts.tolist()[:20]}"
            )
        if int(counts.sum()) != len(rewards) or len(tasks) != len(rewards):
            raise ValueError(
                f"arrays 'pair_counts' (total {int(counts.sum())}), 'pair_tasks' ({len(tasks)} "
                f"rows) and 'pair_rewards' ({len(rewards)}) do not agree"
            )
        if ((tasks < 0.0) | (tasks > 1.0)).any():
            raise ValueError("array 'pair_tasks' has tasks outside the unit cube")
        ends = np.cumsum(counts)
        for node in range(self.n_nodes):
            chunk = slice(int(ends[node] - counts[node]), int(ends[node]))
            self._check_inside(node, tasks[chunk])
            self.buffers[node].assign(tasks[chunk], rewards[chunk])

    def _check_inside(self, node: int, tasks: np.ndarray) -> None:
        """Every task of ``node``'s pairs routes through ``node``."""
        child = node
        while self.parent[child] >= 0:
            up = self.parent[child]
            column, threshold = tasks[:, self.split_dim[up]], self.threshold[up]
            inside = column <= threshold if child == self.child[up] else column > threshold
            if not inside.all():
                raise ValueError(
                    f"array 'pair_tasks': a pair of node {node} lies outside its box (the split "
                    f"of node {up} sends it elsewhere)"
                )
            child = up


def _check_structure(
    dim: int, parents: np.ndarray, split_dims: np.ndarray, thresholds: np.ndarray
) -> None:
    """Parents, split dimensions and thresholds of a tree grown by successive splits."""
    n = len(parents)
    if n < 1 or n % 2 == 0 or split_dims.shape != (n,) or thresholds.shape != (n,):
        raise ValueError(
            f"arrays 'parents', 'split_dims' and 'thresholds' must have one entry per node and an "
            f"odd number of nodes, got shapes {parents.shape}, {split_dims.shape}, "
            f"{thresholds.shape}"
        )
    if parents[0] != -1:
        raise ValueError(f"array 'parents': the root (node 0) has parent {int(parents[0])}, not -1")
    lower, upper = parents[1::2], parents[2::2]
    index = np.arange(1, n, 2)
    if (lower != upper).any() or (lower < 0).any() or (lower >= index).any():
        raise ValueError(
            "array 'parents': nodes must come in pairs (2i + 1, 2i + 2) of children of one "
            "earlier node"
        )
    has_children = np.zeros(n, dtype=bool)
    has_children[lower] = True
    if len(np.unique(lower)) != len(lower):
        raise ValueError("array 'parents': a node has more than two children")
    inner = split_dims >= 0
    if (inner != has_children).any() or (split_dims >= dim).any() or (split_dims < -1).any():
        raise ValueError(
            f"array 'split_dims' must be a dimension in [0, {dim}) exactly for the nodes with "
            f"children and -1 for the leaves, got {split_dims.tolist()[:20]}"
        )
    if np.isnan(thresholds[inner]).any() or not np.isnan(thresholds[~inner]).all():
        raise ValueError("array 'thresholds' must be NaN exactly at the leaves")
