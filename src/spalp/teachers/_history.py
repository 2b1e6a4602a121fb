"""Episode history of the learning-progress teachers and its exact nearest-neighbour search."""

from __future__ import annotations

import numpy as np

__all__ = ["EpisodeHistory"]

# Episodes with at most this many earlier episodes get ALP 0 (as the original ALP-GMM does).
MIN_NEIGHBOURS = 6


class EpisodeHistory:
    """Growable arrays of (task, reward, reward of the task's nearest earlier neighbour).

    The nearest neighbour of a new task is searched, exactly and in Euclidean distance, among all
    earlier tasks (or the last ``max_history`` when capped). The search uses a k-d tree over the
    first ``m`` points plus brute force over the rest, where ``m`` is a multiple of ``block`` that
    depends only on the number of points: two histories holding the same points answer every query
    the same way, whatever order of saves and loads produced them.

    Ties: the earlier of two equidistant points in the brute-force part wins; a tree point wins over
    an equidistant newer point; within the tree, ties are resolved by scipy's ``cKDTree``.
    """

    def __init__(self, dim: int, *, max_history: int | None = None, block: int = 2048):
        self.dim = dim
        self.max_history = max_history
        self.block = block
        self.n = 0
        self._tasks = np.empty((1024, dim))
        self._rewards = np.empty(1024)
        self._nn_rewards = np.empty(1024)
        self._sqnorms = np.empty(1024)  # |task|^2, for the brute-force ranking
        self._max_sqnorm = 0.0
        self._tree = None
        self._tree_size = 0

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
        return self._nn_rewards[: self.n]

    def _grow(self) -> None:
        cap = 2 * self._tasks.shape[0]
        for name in ("_tasks", "_rewards", "_nn_rewards", "_sqnorms"):
            old = getattr(self, name)
            new = np.empty((cap, *old.shape[1:]))
            new[: self.n] = old[: self.n]
            setattr(self, name, new)

    def add(self, task: np.ndarray, reward: float) -> float:
        """Append an episode; returns the reward of its nearest earlier neighbour."""
        nn_reward = reward
        start = 0 if self.max_history is None else max(0, self.n - self.max_history)
        if self.n - start >= MIN_NEIGHBOURS:
            nn_reward = float(self._rewards[self._nearest(task, start)])
        if self.n == self._tasks.shape[0]:
            self._grow()
        self._tasks[self.n] = task
        sq = float((task * task).sum())
        self._sqnorms[self.n] = sq
        self._max_sqnorm = max(self._max_sqnorm, sq)
        self._rewards[self.n] = reward
        self._nn_rewards[self.n] = nn_reward
        self.n += 1
        return nn_reward

    def _nearest(self, task: np.ndarray, start: int) -> int:
        if self.max_history is not None:
            return self._brute(task, start, self.n)[0]
        m = (self.n // self.block) * self.block
        if m != self._tree_size:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self._tasks[:m].copy()) if m else None
            self._tree_size = m
        if self._tree is None:
            return self._brute(task, 0, self.n)[0]
        dist, i = self._tree.query(task, k=1)
        if self.n > m:
            j, d2 = self._brute(task, m, self.n)
            if d2 < dist * dist:
                return j
        return int(i)

    def _brute(self, task: np.ndarray, lo: int, hi: int) -> tuple[int, float]:
        """Exact nearest point among ``[lo, hi)`` and its squared distance (earliest on ties).

        ``|p|^2 - 2 p.x`` ranks the points with one matrix-vector product; the few candidates
        within its round-off of the minimum are then re-ranked with exact distances.
        """
        pts = self._tasks[lo:hi]
        approx = self._sqnorms[lo:hi] - 2.0 * (pts @ task)
        j = int(np.argmin(approx))
        slack = 16.0 * np.finfo(float).eps * (self._max_sqnorm + float(task @ task) + 1.0)
        cand = np.flatnonzero(approx <= approx[j] + slack)
        if cand.size == 1:
            diff = pts[j] - task
            return lo + j, float((diff * diff).sum())
        d2 = ((pts[cand] - task) ** 2).sum(axis=1)
        best = int(np.argmin(d2))
        return lo + int(cand[best]), float(d2[best])

    # ------------------------------------------------------------------ state
    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "tasks": self._tasks[: self.n].copy(),
            "rewards": self._rewards[: self.n].copy(),
            "nn_rewards": self._nn_rewards[: self.n].copy(),
        }

    def set_arrays(self, tasks: np.ndarray, rewards: np.ndarray, nn_rewards: np.ndarray) -> None:
        tasks = np.asarray(tasks, dtype=np.float64)
        n = tasks.shape[0]
        if (
            tasks.shape != (n, self.dim)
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
        self._sqnorms = np.empty(cap)
        self._sqnorms[:n] = (tasks * tasks).sum(axis=1)
        self._max_sqnorm = float(self._sqnorms[:n].max()) if n else 0.0
        self.n = n
        self._tree, self._tree_size = None, 0
