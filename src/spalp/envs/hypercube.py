"""The toy hypercube environment (Portelas et al., 2019), with the SPALP paper's extensions.

The "student" is simulated. The unit cube ``[0, 1]^dims`` is cut into ``cubes_per_dim`` cubes per
dimension; each cube has a *competence* in ``[0, cap]`` (percent, ``cap = 100`` by default) that
grows each time the cube is sampled while it is *learnable*. The corner cube ``(0, ..., 0)`` is
learnable from the start; any other cube becomes learnable once one of its *unlocking neighbours*
has competence ``>= threshold``. The score is the percentage of cubes with competence
``> threshold`` (strictly): the "mastered" cubes.

Options beyond the original rules (see ``docs/toy.md`` for the choices and their calibration):

- ``growth="sigmoid"``: competence is a rescaled logistic function of the number of times the cube
  was sampled while learnable, instead of ``+1`` per sample.
- ``transfer=True``: the first time a cube is sampled while learnable, it starts from the average
  competence of its neighbouring cubes and grows on from there.

The implementation keeps its state in plain Python lists and updates the learnable flags and the
mastered count incrementally, so one :meth:`HypercubeEnv.episode` call costs a few microseconds.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from spalp.schema import check_int
from spalp.tasks import TaskSpace

__all__ = [
    "GROWTHS",
    "TRANSFER_NEIGHBOURS",
    "TRANSFER_UNSAMPLED",
    "UNLOCKS",
    "HypercubeEnv",
]

#: Reward growth shapes.
GROWTHS = ("linear", "sigmoid")
#: Unlocking rules. ``"face"``: a face-adjacent neighbour (index +-1 in exactly one dimension,
#: both directions) unlocks. ``"face_previous"``: only face-adjacent neighbours with index - 1
#: unlock. ``"diagonal"``: the original rule, every cube whose index is equal or one less in each
#: dimension (excluding the cube itself).
UNLOCKS = ("face", "face_previous", "diagonal")
#: Which neighbours a newly learnable cube averages over when ``transfer=True``: ``"face"``,
#: ``"face_previous"`` and ``"diagonal"`` are the same sets as the unlocking rules of that name;
#: ``"all"``: every cube whose index differs by at most 1 in each dimension; ``"unlock"``: the
#: cubes that can unlock it under the ``unlock`` rule in use.
TRANSFER_NEIGHBOURS = ("face", "face_previous", "diagonal", "all", "unlock")
#: How never-sampled neighbours enter the transfer average. ``"zero"``: they count with competence
#: 0; ``"skip"``: the average is over the neighbours sampled at least once while learnable (0 if
#: there are none).
TRANSFER_UNSAMPLED = ("zero", "skip")

# Refuse grids whose state would not fit comfortably in memory as Python lists.
_MAX_CUBES = 2_000_000


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
    return str(value)


def _positive_int(name: str, value: Any, minimum: int = 1) -> int:
    return check_int(name, value, ge=minimum)


def _finite_float(name: str, value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a finite number, got {value!r}") from exc
    if isinstance(value, bool) or not math.isfinite(out):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return out


class HypercubeEnv:
    """Toy curriculum environment: a grid of cubes whose competence grows when sampled.

    Parameters
    ----------
    dims:
        Number of relevant task dimensions ``d`` (>= 1).
    cubes_per_dim:
        Cubes per dimension ``n`` (>= 1); the grid has ``n**d`` cubes. The paper uses 10 for
        ``d = 2`` and 5 for ``d = 3``.
    growth:
        ``"linear"`` (the original: +1 competence per learnable sample, up to ``cap``) or
        ``"sigmoid"`` (see ``sigmoid_steps``).
    transfer:
        Simulate transfer learning: the first time a cube is sampled while learnable its competence
        (for sigmoid growth: its sample count, through the inverse sigmoid) starts from the average
        competence of its neighbours (``transfer_neighbours``, ``transfer_unsampled``), then that
        sample's normal growth step is applied.
    unlock:
        Which neighbours unlock a cube, one of :data:`UNLOCKS`. Default ``"face"`` (both
        directions), which reproduces the SPALP paper's random-teacher rows.
    threshold:
        Competence (percent) at which a cube unlocks its neighbours (``>=``) and above which
        it counts as mastered (``>``, strict). ``0 < threshold <= cap``.
    cap:
        Maximum competence (percent); the reward is ``competence / cap``, in ``[0, 1]``.
    task_dims:
        Dimension of the task space ``[0, 1]^task_dims`` (default ``dims``). Coordinates beyond the
        first ``dims`` are validated but ignored ("irrelevant dimensions").
    sigmoid_steps:
        Sigmoid growth only: number ``S`` of learnable samples after which the competence reaches
        ``cap``. The competence after ``c`` samples is ``cap * (g(c) - g(0)) / (g(S) - g(0))`` for
        ``c <= S`` (``cap`` beyond), with ``g(c) = 1 / (1 + exp(-k * (c / S - m)))``. Default 112:
        with the default shape the competence first reaches 75 at the 57th sample (76th for
        linear growth), calibrated on the paper's random rows (``docs/toy.md``).
    sigmoid_midpoint:
        ``m``, the midpoint of the logistic as a fraction of ``sigmoid_steps``, in ``(0, 1)``.
        Default 0.3 (steepest growth after about 34 samples).
    sigmoid_steepness:
        ``k`` (> 0), the dimensionless steepness of the logistic (per ``sigmoid_steps`` samples).
        Default 6: the growth per sample starts at about half its peak (slow start). Midpoint and
        steepness were picked among S-shaped curves by the random-teacher rows (``docs/toy.md``).
    transfer_neighbours:
        Which neighbours are averaged, one of :data:`TRANSFER_NEIGHBOURS`.
    transfer_unsampled:
        How never-sampled neighbours count, one of :data:`TRANSFER_UNSAMPLED`.
    seed:
        Accepted for a uniform environment API; the environment is deterministic and draws no
        random numbers.

    Attributes
    ----------
    task_space:
        ``TaskSpace.unit(task_dims)``.
    n_episodes_:
        Number of :meth:`episode` calls since construction or the last :meth:`reset`.
    """

    def __init__(
        self,
        dims: int = 2,
        cubes_per_dim: int = 10,
        *,
        growth: str = "linear",
        transfer: bool = False,
        unlock: str = "face",
        threshold: float = 75.0,
        cap: float = 100.0,
        task_dims: int | None = None,
        sigmoid_steps: float = 112.0,
        sigmoid_midpoint: float = 0.3,
        sigmoid_steepness: float = 6.0,
        transfer_neighbours: str = "face",
        transfer_unsampled: str = "zero",
        seed: int | None = None,
    ) -> None:
        self.dims = _positive_int("dims", dims)
        self.cubes_per_dim = _positive_int("cubes_per_dim", cubes_per_dim)
        n_cubes = self.cubes_per_dim**self.dims
        if n_cubes > _MAX_CUBES:
            raise ValueError(
                f"cubes_per_dim**dims = {n_cubes} cubes is too many; at most {_MAX_CUBES} allowed"
            )
        self.growth = _choice("growth", growth, GROWTHS)
        if not isinstance(transfer, bool | np.bool_):
            raise ValueError(f"transfer must be True or False, got {transfer!r}")
        self.transfer = bool(transfer)
        self.unlock = _choice("unlock", unlock, UNLOCKS)
        self.cap = _finite_float("cap", cap)
        if self.cap <= 0:
            raise ValueError(f"cap must be > 0, got {cap!r}")
        self.threshold = _finite_float("threshold", threshold)
        if not 0 < self.threshold <= self.cap:
            raise ValueError(
                f"threshold must satisfy 0 < threshold <= cap = {self.cap!r}, got {threshold!r}"
            )
        if task_dims is None:
            task_dims = self.dims
        self.task_dims = _positive_int("task_dims", task_dims)
        if self.task_dims < self.dims:
            raise ValueError(f"task_dims must be >= dims = {self.dims}, got {task_dims!r}")
        self.sigmoid_steps = _finite_float("sigmoid_steps", sigmoid_steps)
        if self.sigmoid_steps <= 0:
            raise ValueError(f"sigmoid_steps must be > 0, got {sigmoid_steps!r}")
        self.sigmoid_midpoint = _finite_float("sigmoid_midpoint", sigmoid_midpoint)
        if not 0 < self.sigmoid_midpoint < 1:
            raise ValueError(f"sigmoid_midpoint must be in (0, 1), got {sigmoid_midpoint!r}")
        self.sigmoid_steepness = _finite_float("sigmoid_steepness", sigmoid_steepness)
        if self.sigmoid_steepness <= 0:
            raise ValueError(f"sigmoid_steepness must be > 0, got {sigmoid_steepness!r}")
        self.transfer_neighbours = _choice(
            "transfer_neighbours", transfer_neighbours, TRANSFER_NEIGHBOURS
        )
        self.transfer_unsampled = _choice(
            "transfer_unsampled", transfer_unsampled, TRANSFER_UNSAMPLED
        )
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)):
            raise ValueError(f"seed must be an integer or None, got {seed!r}")
        self.seed = seed

        self.task_space = TaskSpace.unit(self.task_dims)
        self._n_cubes = n_cubes
        self._task_shape = (self.task_dims,)
        # Logistic constants for the sigmoid growth (also used by the transfer inverse).
        self._g0 = self._logistic(0.0)
        self._g_range = self._logistic(self.sigmoid_steps) - self._g0

        # Neighbour tables over flat (C-order) cube indices, computed once.
        self._unlocks = self._dependents()  # cube -> cubes it unlocks
        if self.transfer:
            self._transfer_from = self._transfer_table()  # cube -> cubes averaged on first sample
        self.reset()

    # ------------------------------------------------------------------ grid geometry
    def _coords(self) -> list[tuple[int, ...]]:
        return list(itertools.product(range(self.cubes_per_dim), repeat=self.dims))

    def _flat(self, coord: tuple[int, ...]) -> int | None:
        """Flat C-order index of ``coord``, or None when it lies outside the grid."""
        n = self.cubes_per_dim
        flat = 0
        for i in coord:
            if not 0 <= i < n:
                return None
            flat = flat * n + i
        return flat

    def _offsets(self, kind: str) -> list[tuple[int, ...]]:
        """Index offsets of the neighbours of a cube that unlock it / are averaged by it."""
        d = self.dims
        unit = [tuple(int(j == k) for j in range(d)) for k in range(d)]
        if kind == "face":
            return [tuple(s * u for u in e) for e in unit for s in (-1, 1)]
        if kind == "face_previous":
            return [tuple(-u for u in e) for e in unit]
        if kind == "diagonal":
            return [o for o in itertools.product((-1, 0), repeat=d) if any(o)]
        if kind == "all":
            return [o for o in itertools.product((-1, 0, 1), repeat=d) if any(o)]
        raise AssertionError(kind)

    def _neighbours(self, kind: str) -> list[list[int]]:
        """For each flat cube, the flat indices of the cubes at the offsets of ``kind``."""
        offsets = self._offsets(kind)
        table = []
        for coord in self._coords():
            shifted = (tuple(c + o for c, o in zip(coord, off, strict=True)) for off in offsets)
            flats = (self._flat(s) for s in shifted)
            table.append([f for f in flats if f is not None])
        return table

    def _dependents(self) -> list[list[int]]:
        """For each cube, the cubes that it unlocks (the inverse of the "unlocked by" relation)."""
        out: list[list[int]] = [[] for _ in range(self._n_cubes)]
        for cube, unlockers in enumerate(self._neighbours(self.unlock)):
            for u in unlockers:
                out[u].append(cube)
        return out

    def _transfer_table(self) -> list[list[int]]:
        kind = self.unlock if self.transfer_neighbours == "unlock" else self.transfer_neighbours
        return self._neighbours(kind)

    # ------------------------------------------------------------------ growth functions
    def _logistic(self, count: float) -> float:
        z = -self.sigmoid_steepness * (count / self.sigmoid_steps - self.sigmoid_midpoint)
        return 1.0 / (1.0 + math.exp(z))

    def sigmoid_competence(self, count: float) -> float:
        """Competence (percent) of a cube after ``count`` learnable samples, sigmoid growth."""
        if count >= self.sigmoid_steps:
            return self.cap
        if count <= 0:
            return 0.0
        return self.cap * (self._logistic(count) - self._g0) / self._g_range

    def sigmoid_count(self, competence: float) -> float:
        """Inverse of :meth:`sigmoid_competence`: the sample count that yields ``competence``."""
        if competence >= self.cap:
            return self.sigmoid_steps
        if competence <= 0:
            return 0.0
        g = self._g0 + competence / self.cap * self._g_range
        logit = math.log(g / (1.0 - g))
        return self.sigmoid_steps * (self.sigmoid_midpoint + logit / self.sigmoid_steepness)

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Put every cube back to competence 0, only the corner cube learnable."""
        n = self._n_cubes
        self._comp: list[float] = [0.0] * n
        self._count: list[float] = [0.0] * n  # learnable samples (sigmoid growth)
        self._sampled: list[bool] = [False] * n  # sampled at least once while learnable
        self._learnable: list[bool] = [False] * n
        self._learnable[0] = True
        self._unlocked_others: list[bool] = [False] * n  # reached >= threshold already
        self._mastered: list[bool] = [False] * n  # reached > threshold already
        self._n_mastered = 0
        self.n_episodes_ = 0

    @property
    def competence_(self) -> np.ndarray:
        """Competence (percent) of every cube, a read-only float array of shape ``(n,) * dims``."""
        arr = np.array(self._comp, dtype=np.float64).reshape((self.cubes_per_dim,) * self.dims)
        arr.setflags(write=False)
        return arr

    @property
    def learnable_(self) -> np.ndarray:
        """Whether each cube is learnable, a read-only bool array of shape ``(n,) * dims``."""
        arr = np.array(self._learnable, dtype=bool).reshape((self.cubes_per_dim,) * self.dims)
        arr.setflags(write=False)
        return arr

    @property
    def n_cubes(self) -> int:
        """Total number of cubes ``cubes_per_dim ** dims``."""
        return self._n_cubes

    def cube_of(self, task: ArrayLike) -> tuple[int, ...]:
        """Grid index (length ``dims``) of the cube containing ``task`` (validated)."""
        x = self.task_space.check(task).tolist()
        n = self.cubes_per_dim
        return tuple(min(int(v * n), n - 1) for v in x[: self.dims])

    def score(self) -> float:
        """Percentage (0..100) of cubes with competence strictly above ``threshold``."""
        return 100.0 * self._n_mastered / self._n_cubes

    # ------------------------------------------------------------------ the episode
    def episode(self, task: ArrayLike) -> float:
        """Sample ``task`` (shape ``(task_dims,)``, in ``[0, 1]``) once; return a reward in [0, 1].

        The reward is the cube's competence after this sample divided by ``cap``; a cube that is
        not learnable returns 0 and nothing changes. Raises ``ValueError`` (from
        ``task_space.check``) for a task of the wrong shape, non-finite or out of bounds.
        """
        # Fast path for the common case (a float64 vector inside the box); anything else goes
        # through TaskSpace.check, which raises the precise error or clips round-off.
        if (
            type(task) is np.ndarray
            and task.dtype == np.float64
            and task.shape == self._task_shape
        ):
            x = task.tolist()
            s = sum(x)
            if not (s == s and min(x) >= 0.0 and max(x) <= 1.0):  # s != s: a NaN
                x = self.task_space.check(task).tolist()
        else:
            x = self.task_space.check(task).tolist()

        n = self.cubes_per_dim
        flat = 0
        for k in range(self.dims):
            i = int(x[k] * n)
            if i >= n:  # coordinate 1.0 belongs to the last cube
                i = n - 1
            flat = flat * n + i

        self.n_episodes_ += 1
        if not self._learnable[flat]:
            return 0.0

        cap = self.cap
        if self.growth == "linear":
            if self.transfer and not self._sampled[flat]:
                self._sampled[flat] = True
                c = self._transfer_start(flat)
            else:
                c = self._comp[flat]
            c += 1.0
            if c > cap:
                c = cap
        else:
            if self.transfer and not self._sampled[flat]:
                self._sampled[flat] = True
                count = self.sigmoid_count(self._transfer_start(flat)) + 1.0
            else:
                self._sampled[flat] = True
                count = self._count[flat] + 1.0
            self._count[flat] = count
            c = self.sigmoid_competence(count)
        self._comp[flat] = c

        thr = self.threshold
        if c >= thr and not self._unlocked_others[flat]:
            self._unlocked_others[flat] = True
            learnable = self._learnable
            for j in self._unlocks[flat]:
                learnable[j] = True
        if c > thr and not self._mastered[flat]:
            self._mastered[flat] = True
            self._n_mastered += 1
        return c / cap

    def _transfer_start(self, flat: int) -> float:
        """Average competence of the transfer neighbours of cube ``flat`` (percent)."""
        neigh = self._transfer_from[flat]
        if self.transfer_unsampled == "zero":
            # Every neighbour counts; unsampled ones have competence 0.
            return sum(self._comp[j] for j in neigh) / len(neigh) if neigh else 0.0
        vals = [self._comp[j] for j in neigh if self._sampled[j]]
        return sum(vals) / len(vals) if vals else 0.0

    def __repr__(self) -> str:
        return (
            f"HypercubeEnv(dims={self.dims}, cubes_per_dim={self.cubes_per_dim}, "
            f"growth={self.growth!r}, transfer={self.transfer}, unlock={self.unlock!r}, "
            f"task_dims={self.task_dims})"
        )
