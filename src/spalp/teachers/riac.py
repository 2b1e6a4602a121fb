"""RIAC (Baranes & Oudeyer, 2009), as the ALP-GMM paper's baseline code runs it.

The task space is cut into a tree of boxes. Every node (the root, inner nodes and leaves) keeps
the latest ``max_region_size + 1`` (task, reward) pairs that fell inside it, and its absolute
learning progress (ALP): the gap between the mean reward of the older and of the newer half of
its last ``alp_window_size`` rewards. A leaf that overflows is split in two along the one of
``n_split_attempts`` random cuts whose halves differ most in ALP (each half must hold at least
``min_region_size`` pairs and be at least ``min_dims_range_ratio`` of the task space wide);
when no cut qualifies, its oldest pairs are dropped instead.

Tasks come from three modes: 10 % near the lowest-reward pair of a region picked in proportion
to its ALP (Gaussian noise of ``low_reward_noise`` task units), 20 % uniform over the whole
space, 70 % uniform inside a region picked in proportion to its ALP. Where this differs from the
original code (its quirks, fixed or kept) is listed in ``docs/baselines.md``.

Read top to bottom: :meth:`RIAC._sample_unit`, :meth:`RIAC._update`, :meth:`RIAC._split`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from spalp.schema import check_int
from spalp.tasks import TaskSpace
from spalp.teachers._alp_params import check_reward_range
from spalp.teachers._baseline_params import check_flag, check_real, scale_reward
from spalp.teachers._checks import get_float_array, get_int
from spalp.teachers._regions import RegionTree
from spalp.teachers.base import Teacher
from spalp.teachers.registry import register

__all__ = ["LOW_REWARD_RATIO", "MAX_CUT_DRAWS", "RANDOM_RATIO", "RIAC"]

#: Share of tasks drawn near the lowest reward of a region (fixed in the original).
LOW_REWARD_RATIO = 0.1
#: Share of tasks drawn uniformly over the whole task space (fixed in the original).
RANDOM_RATIO = 0.2
#: Draws of one split candidate before it is given up when no cut leaves ``min_region_size``
#: pairs on both sides (the original retried forever).
MAX_CUT_DRAWS = 100
#: Margin (task units) kept from a region's walls by the low-reward mode, as the original.
WALL_MARGIN = 1e-5
_COUNTERS = ("n_low_reward_samples", "n_random_samples", "n_region_samples", "n_failed_splits",
             "n_abandoned_cuts")  # fmt: skip
_TREE_KEYS = ("parents", "split_dims", "thresholds", "pair_counts", "pair_tasks", "pair_rewards")
_FLOAT_MAX = float(np.finfo(np.float64).max)


@register("riac", "r-iac")
class RIAC(Teacher):
    """RIAC teacher (defaults: the original teachDeepRL implementation's).

    Parameters
    ----------
    task_space: the task space.
    max_region_size: ``M``, pairs a leaf holds before it is split (200); every node keeps its
        latest ``M + 1`` pairs.
    alp_window_size: rewards a region's ALP looks at (``None``: ``M``; at least 2).
    n_split_attempts: random cuts tried per split (50; the original's ``nb_split_attempts``).
    min_region_size: pairs each half of a cut must hold (``None``: ``M / 20`` rounded up, i.e.
        10; ``2 * min_region_size <= M + 1``).
    min_dims_range_ratio: smallest side of a region, as a fraction of the task space's range in
        that dimension (1/15), in [0, 1].
    discard_ratio: after a failed split the oldest ``floor(M * discard_ratio)`` pairs of the
        leaf are dropped (1/4: 50), in [0, 1].
    sampling_in_leaves_only: pick regions among the leaves only (default: all nodes).
    low_reward_noise: standard deviation (task units, every dimension) of the noise of the
        low-reward mode (0.1).
    reward_range: ``(low, high)`` mapped linearly onto [0, 1] and clipped before use, as the
        original controller did for returns in [-150, 350]; ``None`` (default) uses rewards as
        given (every decision depends only on differences of mean rewards, but clipping does not).
    seed: seed of every random draw (dimensions, cuts, modes, regions, tasks).

    Notes
    -----
    Any finite reward is accepted; an ALP too large for a float is stored as the largest float.
    An ``update`` that raises leaves the teacher exactly as it was.
    """

    _param_names = (
        "max_region_size",
        "alp_window_size",
        "n_split_attempts",
        "min_region_size",
        "min_dims_range_ratio",
        "discard_ratio",
        "sampling_in_leaves_only",
        "low_reward_noise",
        "reward_range",
    )

    def __init__(
        self,
        task_space: TaskSpace,
        *,
        max_region_size: int = 200,
        alp_window_size: int | None = None,
        n_split_attempts: int = 50,
        min_region_size: int | None = None,
        min_dims_range_ratio: float = 1 / 15,
        discard_ratio: float = 1 / 4,
        sampling_in_leaves_only: bool = False,
        low_reward_noise: float = 0.1,
        reward_range: tuple[float, float] | None = None,
        seed: int | None = None,
    ):
        super().__init__(task_space, seed=seed)
        self.max_region_size = check_int("max_region_size", max_region_size)
        self.alp_window_size = (
            None if alp_window_size is None else check_int("alp_window_size", alp_window_size, ge=2)
        )
        self.n_split_attempts = check_int("n_split_attempts", n_split_attempts)
        self.min_region_size = (
            None if min_region_size is None else check_int("min_region_size", min_region_size, ge=0)
        )
        if 2 * self.min_pairs > self.max_region_size + 1:
            raise ValueError(
                f"min_region_size = {min_region_size!r} leaves no possible split: both halves of "
                f"max_region_size + 1 = {self.max_region_size + 1} pairs need that many; allowed: "
                f"0 <= min_region_size <= {(self.max_region_size + 1) // 2}"
            )
        self.min_dims_range_ratio = check_real(
            "min_dims_range_ratio", min_dims_range_ratio, low=0.0, high=1.0
        )
        self.discard_ratio = check_real("discard_ratio", discard_ratio, low=0.0, high=1.0)
        self.sampling_in_leaves_only = check_flag(
            "sampling_in_leaves_only", sampling_in_leaves_only
        )
        self.low_reward_noise = check_real("low_reward_noise", low_reward_noise, low=0.0)
        self.reward_range = check_reward_range(reward_range)
        self._reset_state()

    def _reset_state(self) -> None:
        self.tree_ = RegionTree(self.task_space.dim, self.max_region_size + 1)
        for name in _COUNTERS:
            setattr(self, name + "_", 0)

    @property
    def window(self) -> int:
        """Rewards a region's ALP looks at."""
        return self.max_region_size if self.alp_window_size is None else self.alp_window_size

    @property
    def min_pairs(self) -> int:
        """Pairs each half of a cut must hold (``ceil(M / 20)`` by default, as ``>= M / 20``)."""
        if self.min_region_size is None:
            return math.ceil(self.max_region_size / 20)
        return self.min_region_size

    @property
    def n_discard(self) -> int:
        """Oldest pairs dropped from a leaf after a failed split."""
        return math.floor(self.max_region_size * self.discard_ratio)

    # ------------------------------------------------------------------ sampling
    def _sample_unit(self) -> np.ndarray:
        u = self.rng_.random()
        if u < LOW_REWARD_RATIO:
            self.n_low_reward_samples_ += 1
            return self._near_lowest_reward(self._pick_region())
        if u < LOW_REWARD_RATIO + RANDOM_RATIO:
            self.n_random_samples_ += 1
            return self.rng_.random(self.task_space.dim)
        self.n_region_samples_ += 1
        return self._uniform_in(self._pick_region())

    def regions(self) -> np.ndarray:
        """int64 indices of the nodes tasks are drawn from (all nodes, or the leaves only)."""
        if self.sampling_in_leaves_only:
            return self.tree_.leaves
        return np.arange(self.tree_.n_nodes)

    def _pick_region(self) -> int:
        """A region in proportion to its ALP (uniformly when every ALP is 0)."""
        tree = self.tree_
        leaves = self.sampling_in_leaves_only
        alps = tree.alps[tree.leaves] if leaves else tree.alps[: tree.n_nodes]
        with np.errstate(over="ignore"):  # ALPs near the float limit may sum to inf: see below
            cum = np.cumsum(alps)
        total = float(cum[-1])
        if total == 0.0:  # ALPs are >= 0: all of them are 0
            j = int(self.rng_.integers(len(alps)))
        else:
            if not math.isfinite(total):  # ALPs near the float limit: only their ratios matter
                cum = np.cumsum(alps / alps.max())
                total = float(cum[-1])
            j = int(np.searchsorted(cum, self.rng_.random() * total, side="right"))
            if j >= len(alps):  # u * total rounded up to the total: the last region with ALP
                j = int(np.flatnonzero(alps)[-1])
        return int(tree.leaves[j]) if leaves else j

    def _uniform_in(self, node: int) -> np.ndarray:
        low, high = self.tree_.low[node], self.tree_.high[node]
        return low + self.rng_.random(self.task_space.dim) * (high - low)

    def _near_lowest_reward(self, node: int) -> np.ndarray:
        """The task of the region's lowest-reward pair (the oldest on ties) plus Gaussian noise
        (task units), clipped to the region's box less :data:`WALL_MARGIN`; uniform in the box
        while the region holds no pair (the very first call)."""
        buffer = self.tree_.buffers[node]
        if not len(buffer):
            return self._uniform_in(node)
        space = self.task_space
        task = space.from_unit(buffer.tasks[int(np.argmin(buffer.rewards))])
        task += self.low_reward_noise * self.rng_.standard_normal(space.dim)
        low, high = space.from_unit(self.tree_.low[node]), space.from_unit(self.tree_.high[node])
        margin = np.minimum(WALL_MARGIN, 0.5 * (high - low))
        return space.to_unit(np.clip(task, low + margin, high - margin))

    # ------------------------------------------------------------------ learning
    def _update(self, unit_task: np.ndarray, reward: float, info: dict[str, Any]) -> None:
        tree = self.tree_
        path = tree.route(unit_task)
        leaf = path[-1]
        undo = tree.undo_point(path)
        splits = len(tree.buffers[leaf]) >= self.max_region_size  # only a split draws numbers
        counters = {name: getattr(self, name + "_") for name in _COUNTERS} if splits else {}
        rng_state = self.rng_.bit_generator.state if splits else None
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                reward = scale_reward(reward, self.reward_range)
                for node in path:
                    tree.buffers[node].append(unit_task, reward)
                if splits:
                    self._split(leaf)
                alps = tree.alps
                for node in path:
                    alps[node] = self._alp(tree.buffers[node].rewards)
        except BaseException:
            tree.undo(undo)
            for name, value in counters.items():
                setattr(self, name + "_", value)
            if rng_state is not None:
                self.rng_.bit_generator.state = rng_state
            raise

    def alp(self, rewards: np.ndarray) -> float:
        """ALP of a region holding ``rewards`` (float64 ``(n,)``, oldest first): 0 for at most 2
        rewards, else ``|mean(older) - mean(newer)|`` over the last ``w = min(n, window)``
        rewards, the newer part being the last ``floor(w / 2)``. Saturates at the largest
        float."""
        with np.errstate(over="ignore", invalid="ignore"):
            return self._alp(np.asarray(rewards, dtype=np.float64))

    def _alp(self, rewards: np.ndarray) -> float:
        """:meth:`alp`, to be called with numpy's overflow warnings off."""
        n = rewards.shape[0]
        if n <= 2:
            return 0.0
        w = min(n, self.window)
        h = w // 2
        older = _sum(rewards[n - w : n - h]) / (w - h)
        newer = _sum(rewards[n - h :]) / h
        if not (math.isfinite(older) and math.isfinite(newer)):  # the sums overflowed
            older, newer = _mean(rewards[n - w : n - h]), _mean(rewards[n - h :])
        gap = abs(older - newer)
        return gap if gap <= _FLOAT_MAX else _FLOAT_MAX

    def _split(self, leaf: int) -> None:
        """Split the overflowing ``leaf`` along the best of ``n_split_attempts`` random cuts,
        or drop its oldest ``n_discard`` pairs when no cut is valid."""
        buffer = self.tree_.buffers[leaf]
        low, high = self.tree_.low[leaf], self.tree_.high[leaf]
        best_score, best = 0.0, None
        for _ in range(self.n_split_attempts):
            cut = self._draw_cut(buffer.tasks, low, high)
            if cut is None:
                self.n_abandoned_cuts_ += 1
                continue
            dim, threshold, in_lower = cut
            ratio = self.min_dims_range_ratio
            if threshold - low[dim] < ratio or high[dim] - threshold < ratio:
                continue  # a side narrower than the ratio of the task space: not valid
            rewards = buffer.rewards
            score = abs(self._alp(rewards[in_lower]) - self._alp(rewards[~in_lower]))
            if score >= best_score:  # the later of equal candidates wins, as the original
                best_score, best = score, cut
        if best is None:
            buffer.drop_oldest(self.n_discard)
            self.n_failed_splits_ += 1
            return
        lower = self.tree_.split(leaf, *best)
        for child in (lower, lower + 1):
            self.tree_.alps[child] = self._alp(self.tree_.buffers[child].rewards)

    def _draw_cut(
        self, tasks: np.ndarray, low: np.ndarray, high: np.ndarray
    ) -> tuple[int, float, np.ndarray] | None:
        """A random cut ``(dim, threshold, in_lower)`` leaving at least ``min_pairs`` pairs on
        both sides, drawn at most :data:`MAX_CUT_DRAWS` times (``None`` if none did)."""
        n, need = len(tasks), self.min_pairs
        for _ in range(MAX_CUT_DRAWS):
            dim = int(self.rng_.integers(self.task_space.dim))
            threshold = float(low[dim] + self.rng_.random() * (high[dim] - low[dim]))
            in_lower = tasks[:, dim] <= threshold
            n_lower = int(np.count_nonzero(in_lower))
            if n_lower >= need and n - n_lower >= need:
                return dim, threshold, in_lower
        return None

    # ------------------------------------------------------------------ reporting
    def metrics(self) -> dict[str, float]:
        out = super().metrics()
        alps = self.tree_.alps[self.regions()]
        n_samples = sum(
            getattr(self, f"n_{m}_samples_") for m in ("low_reward", "random", "region")
        )
        out.update(
            n_regions=float(self.tree_.n_nodes),
            n_leaves=float(len(self.tree_.leaves)),
            n_splits=float((self.tree_.n_nodes - 1) // 2),
            n_failed_splits=float(self.n_failed_splits_),
            max_alp=float(alps.max()),
            mean_alp=float(alps.mean()),
            random_share=self.n_random_samples_ / n_samples if n_samples else 1.0,
            low_reward_share=self.n_low_reward_samples_ / n_samples if n_samples else 0.0,
        )
        return out

    # ------------------------------------------------------------------ state
    def _get_scalars(self) -> dict[str, Any]:
        return {name: getattr(self, name + "_") for name in _COUNTERS}

    def _set_scalars(self, scalars: dict[str, Any]) -> None:
        for name in _COUNTERS:
            setattr(self, name + "_", get_int(scalars, name, where="scalar"))

    def _get_arrays(self) -> dict[str, np.ndarray]:
        return self.tree_.arrays()

    def _set_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        extra = sorted(set(arrays) - set(_TREE_KEYS))
        if extra:
            raise ValueError(f"unexpected arrays {extra} for a {type(self).__name__}")
        structure = (
            _get_int_array(arrays, "parents"),
            _get_int_array(arrays, "split_dims"),
            get_float_array(arrays, "thresholds", (None,), finite=False),
        )
        counts = _get_int_array(arrays, "pair_counts")
        tasks = get_float_array(arrays, "pair_tasks", (None, self.task_space.dim))
        rewards = get_float_array(arrays, "pair_rewards", (None,))
        if self.reward_range is not None and ((rewards < 0.0) | (rewards > 1.0)).any():
            raise ValueError(
                "array 'pair_rewards' must hold rewards in [0, 1] (the teacher has a "
                f"reward_range), got values from {rewards.min()!r} to {rewards.max()!r}"
            )
        self._reset_state()
        self.tree_ = RegionTree.from_arrays(
            self.task_space.dim,
            self.max_region_size + 1,
            self.min_dims_range_ratio,
            structure,
            (counts, tasks, rewards),
        )
        for node, buffer in enumerate(self.tree_.buffers):
            self.tree_.alps[node] = self.alp(buffer.rewards)

    def _check_state(self) -> None:
        """The root gets every pair: as many as were reported (at most ``M + 1``), fewer only
        after failed splits of the root while it was the only leaf."""
        tree, n = self.tree_, self.n_episodes_
        root, capacity = len(tree.buffers[0]), self.max_region_size + 1
        may_have_dropped = tree.split_dim[0] < 0 and self.n_failed_splits_ > 0
        if root > min(n, capacity) or (root != min(n, capacity) and not may_have_dropped):
            raise ValueError(
                f"'n_episodes' is {n} but the root holds {root} pairs (expected "
                f"{min(n, capacity)}{' or fewer' if may_have_dropped else ''})"
            )
        # A leaf holds at most M pairs, or M + 1 when a failed split drops none or a split may
        # leave every pair on one side (min_region_size = 0).
        full = self.max_region_size + (self.n_discard == 0 or self.min_pairs == 0)
        if any(len(tree.buffers[leaf]) > full for leaf in tree.leaves):
            raise ValueError(
                f"array 'pair_counts': a leaf holds more than {full} pairs, it would have split"
            )
        self._check_pair_count(n)

    def _check_pair_count(self, n: int) -> None:
        """Every episode's pair is in exactly one leaf, or was dropped: ``n_discard`` by each
        failed split, or (only with a leaf of M + 1 pairs, see above) one by the leaf's FIFO
        in an update that then tried a split; and each split try abandons at most
        ``n_split_attempts`` cuts."""
        tree = self.tree_
        held = sum(len(tree.buffers[leaf]) for leaf in tree.leaves)
        n_splits = (tree.n_nodes - 1) // 2
        tries = self.n_failed_splits_ + n_splits
        low = held + self.n_failed_splits_ * self.n_discard
        high = low if self.n_discard and self.min_pairs else low + tries
        if not low <= n <= high:
            expected = f"{low}" if low == high else f"between {low} and {high}"
            raise ValueError(
                f"'n_episodes' is {n}, but the leaves hold {held} pairs and the "
                f"{self.n_failed_splits_} failed splits (scalar 'n_failed_splits') dropped "
                f"{self.n_failed_splits_ * self.n_discard}: n_episodes must be {expected}"
            )
        if tries > n:
            raise ValueError(
                f"the {n_splits} splits and {self.n_failed_splits_} failed splits (scalar "
                f"'n_failed_splits') are more split tries than the {n} episodes allow"
            )
        if self.n_abandoned_cuts_ > tries * self.n_split_attempts:
            raise ValueError(
                f"scalar 'n_abandoned_cuts' is {self.n_abandoned_cuts_}, more than the "
                f"{tries} split tries of n_split_attempts = {self.n_split_attempts} cuts allow"
            )


_sum = np.add.reduce


def _mean(values: np.ndarray) -> float:
    """Mean of finite ``values`` that is finite even where their sum overflows."""
    return float(_sum(values / len(values)))


def _get_int_array(arrays: dict[str, np.ndarray], name: str) -> np.ndarray:
    """``arrays[name]`` as a 1-D int64 array (``ValueError`` naming it otherwise)."""
    if name not in arrays:
        raise ValueError(f"array {name!r} is missing")
    value = arrays[name]
    if not isinstance(value, np.ndarray) or value.dtype.kind != "i" or value.ndim != 1:
        raise ValueError(f"array {name!r} must be a 1-D integer array, got {value!r:.80}")
    return value.astype(np.int64)
