"""The public record of one mixture fit, as a teacher published it.

A teacher that fits mixtures (ALP-GMM, SPALP) hands a :class:`FitRecord` to every listener
registered with :meth:`spalp.teachers.Teacher.add_fit_listener` right after each fit (after the
episode that triggered it is counted). Everything in it is what the teacher itself computed and
fitted: nobody downstream recomputes ALPs or reads the teacher's private state. Task coordinates
are always in the **unit cube** of the task space (whatever the teacher's working coordinates),
so writers and plots need only the task space to show task units.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["FitListener", "FitRecord"]


@dataclass(frozen=True, eq=False)
class FitRecord:
    """One mixture fit.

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


#: What :meth:`~spalp.teachers.Teacher.add_fit_listener` takes: called with each new record.
FitListener = Callable[[FitRecord], None]
