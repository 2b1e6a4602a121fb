"""The public record of one mixture fit, as a teacher published it.

A teacher that fits mixtures (ALP-GMM, SPALP) hands a :class:`FitRecord` to every listener
registered with :meth:`spalp.teachers.Teacher.add_fit_listener` right after each fit (after the
episode that triggered it is counted). Everything in it is what the teacher itself computed and
fitted: nobody downstream recomputes ALPs or reads the teacher's private state. Task coordinates
are always in the **unit cube** of the task space (whatever the teacher's working coordinates),
so writers and plots need only the task space to show task units.

The ALP-GMM teachers keep their records in ``fits_`` (one per fit, oldest first). A record also
reads as its fit-log row, a read-only mapping of floats (``record["k"]``, ``dict(record)``,
``record == {"episode": 250.0, ...}``), as the rows of ``fits_`` did before they were records.
A teacher loaded from a state file gets its earlier fits back as records of their log only
(:attr:`FitRecord.restored`): empty ``tasks`` and ``alps`` and no mixture, except the last fit,
whose window and mixture are the ones in force (the state file holds no earlier windows; a run's
``mixtures.npz`` does).

The baselines' ``fits_`` rows (Covar-GMM, RIAC has none) are :class:`FitLogRow`: dicts whose
keys also read as attributes (``row.episode``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["FitListener", "FitLogRow", "FitRecord", "TaskHistory"]


@dataclass(frozen=True, eq=False)
class FitRecord(Mapping[str, float]):
    """One mixture fit; as a mapping, its fit-log row (``record["k"]``, ``dict(record)``).

    Attributes
    ----------
    episode: episodes the teacher had seen when it fitted (the fit window ends there).
    k: components of the mixture chosen; 0 when no candidate was usable (the previous mixture,
        if any, stayed in force: ``weights`` etc. are then ``None``).
    mean_alp: mean of the window's ALPs (as the teacher defines ALP: squashed for SPALP).
    criterion: the model-selection score of the chosen mixture (AIC / BIC; NaN for ``k = 0``).
    tasks: float64 ``(w, d)``: the fit window's tasks, unit cube.
    alps: float64 ``(w,)``: the ALP column the EM was fitted on (SPALP: the squashed ALPs; a
        window with ALPs beyond 2**64 is scaled down by a power of two; with ``alp_scale="max"``
        or ``"std"`` divided by its maximum or standard deviation, see docs/teachers.md). The
        ALP coordinate of ``means`` and ``covariances`` is in these units; ``mean_alp`` is not.
    weights: float64 ``(k,)``, or ``None``.
    means: float64 ``(k, d + 1)``: unit-cube task coordinates, then the ALP; or ``None``.
    covariances: float64 ``(k, d + 1, d + 1)`` in the same coordinates; or ``None``.
    alpha: SPALP's squashing parameter for this fit (``inf`` while squashing is off); ``None``
        for teachers without one.
    regularized: whether SPALP's squashing was on; ``None`` for teachers without it.
    reward_bound: SPALP's bound ``r_b`` in force at this fit (with a ladder, the rung the
        window's mean reward was compared with and alpha solved for); ``None`` for teachers
        without one.
    log: the fit's row of the teacher's fit log (``fits_``): name -> float, e.g. ``episode``,
        ``k``, ``mean_alp``, ``criterion`` (and SPALP's ``alpha``, ``regularized``,
        ``mean_reward``). This is what ``fits.csv`` holds.
    restored: ``True`` for a record rebuilt from a state file's fit log: no window and no
        mixture (``tasks`` ``(0, d)``, ``alps`` ``(0,)``), except for the last fit, whose
        window and mixture (the one in force) the teacher rebuilds exactly.
    """

    episode: int
    k: int
    mean_alp: float
    criterion: float
    tasks: np.ndarray
    alps: np.ndarray
    weights: np.ndarray | None = None
    means: np.ndarray | None = None
    covariances: np.ndarray | None = None
    alpha: float | None = None
    regularized: bool | None = None
    reward_bound: float | None = None
    log: Mapping[str, float] = field(default_factory=dict)
    restored: bool = False

    def __getitem__(self, key: str) -> float:
        return self.log[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.log)

    def __len__(self) -> int:
        return len(self.log)

    def __repr__(self) -> str:
        return (
            f"FitRecord(episode={self.episode}, k={self.k}, mean_alp={self.mean_alp!r}, "
            f"criterion={self.criterion!r}, window={self.tasks.shape[0]}, "
            f"restored={self.restored})"
        )

    @property
    def has_mixture(self) -> bool:
        """Whether this fit produced a mixture (``k > 0``)."""
        return self.weights is not None

    @property
    def window(self) -> np.ndarray:
        """float64 ``(w, d + 1)``: the fit rows, ``tasks`` then ``alps`` (what the EM saw)."""
        return np.column_stack([self.tasks, self.alps])

    @classmethod
    def from_teacher(
        cls,
        log: Mapping[str, float],
        tasks: np.ndarray,
        alps: np.ndarray,
        mixture: Any | None,
        **extra: Any,
    ) -> FitRecord:
        """Assemble a record from a fit-log row, the window and the chosen mixture (or ``None``).

        ``tasks``, ``mixture.means`` and ``mixture.covariances`` must already be in unit-cube
        task coordinates; the arrays are copied, so later teacher updates cannot change them.
        """
        arrays: dict[str, np.ndarray | None] = dict.fromkeys(("weights", "means", "covariances"))
        if mixture is not None:
            arrays = {
                "weights": np.array(mixture.weights, dtype=np.float64),
                "means": np.array(mixture.means, dtype=np.float64),
                "covariances": np.array(mixture.covariances, dtype=np.float64),
            }
        criterion = float(log.get("criterion", math.nan))
        return cls(
            episode=int(log["episode"]), k=int(log["k"]), mean_alp=float(log["mean_alp"]),
            criterion=criterion, tasks=np.array(tasks, dtype=np.float64),
            alps=np.array(alps, dtype=np.float64), log=dict(log), **arrays, **extra,
        )  # fmt: skip

    @classmethod
    def from_log(cls, log: Mapping[str, float], dim: int, **extra: Any) -> FitRecord:
        """A :attr:`restored` record of a fit-log row alone: no window, no mixture."""
        return cls.from_teacher(log, np.zeros((0, dim)), np.zeros(0), None, restored=True, **extra)


class FitLogRow(dict):  # type: ignore[type-arg]
    """One row of a baseline's fit log (``fits_`` of Covar-GMM): a ``dict`` of floats whose keys
    also read as attributes (``row.episode``, ``row.k``)."""

    def __getattr__(self, name: str) -> float:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(f"fit-log row has no field {name!r}") from None


@dataclass(frozen=True, eq=False)
class TaskHistory:
    """The episodes a learning-progress teacher has seen, oldest first (``teacher.history()``).

    Attributes
    ----------
    tasks: float64 ``(n, d)``: each episode's task in **task units** (the task space's own).
    unit_tasks: float64 ``(n, d)``: the same tasks in the unit cube of the task space.
    rewards: float64 ``(n,)``: each episode's reward as the teacher saw it: mapped onto [0, 1]
        (clipped) when the teacher has a ``reward_range``, as given otherwise.
    nn_rewards: float64 ``(n,)``: the reward (same units) of each episode's nearest earlier
        episode, its own for the first six (their ALP is 0).
    alps: float64 ``(n,)``: ``|rewards - nn_rewards|``, each episode's absolute learning progress
        before any squashing (SPALP fits squashed ALPs; the fits' own are in ``fits_``).
    """

    tasks: np.ndarray
    unit_tasks: np.ndarray
    rewards: np.ndarray
    nn_rewards: np.ndarray
    alps: np.ndarray

    def __len__(self) -> int:
        return len(self.rewards)


#: What :meth:`~spalp.teachers.Teacher.add_fit_listener` takes: called with each new record.
FitListener = Callable[[FitRecord], None]
