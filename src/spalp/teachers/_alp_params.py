"""Parameter checks of :class:`spalp.teachers.ALPGMM` (and SPALP), each naming the value.

Module-level so that the teacher's constructor stays a list of assignments.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from spalp.tasks import TaskSpace

__all__ = [
    "OUT_OF_RANGE",
    "RAW_TASK_LIMIT",
    "SmallFitWindowWarning",
    "check_choices",
    "check_em_tolerances",
    "check_fraction",
    "check_k_range",
    "check_numpy_backend",
    "check_raw_task_bounds",
    "check_reward_range",
    "warn_small_window",
]

#: What to do with a reward outside ``reward_range``.
OUT_OF_RANGE = ("clip", "error")
#: Largest task bound with ``normalize_tasks=False`` (squared distances must stay finite).
RAW_TASK_LIMIT = 1e100


class SmallFitWindowWarning(UserWarning):
    """The fit window has too few episodes for the largest mixture asked for."""


def warn_small_window(fit_rate: int, k_max: int, dim: int) -> None:
    """Warn when a ``k_max``-component mixture would get fewer than ``dim + 2`` window rows per
    component (each component has a ``(dim + 1)``-dimensional mean and covariance to fit)."""
    per = dim + 2
    if fit_rate < k_max * per:
        warnings.warn(
            f"k_range goes up to {k_max} components, but each fit sees only fit_rate = {fit_rate} "
            f"episodes: fewer than {per} per component in d = {dim} (the EM overfits such "
            f"windows); consider k_range = (2, {max(2, fit_rate // per)}) or a larger fit_rate",
            SmallFitWindowWarning,
            stacklevel=4,
        )


def check_fraction(name: str, value: Any) -> float:
    """``value`` as a float in [0, 1]."""
    if isinstance(value, bool) or not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    return float(value)


def check_k_range(k_range: Any) -> tuple[int, int]:
    """``(min, max)`` numbers of Gaussians, ``1 <= min <= max``."""
    try:
        k_lo, k_hi = (int(k) for k in k_range)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"k_range must be a pair (min, max) of integers, got {k_range!r}") from exc
    if not 1 <= k_lo <= k_hi:
        raise ValueError(f"k_range must satisfy 1 <= min <= max, got {k_range!r}")
    return k_lo, k_hi


def check_choices(**named: tuple[Any, Sequence[str]]) -> None:
    """Each ``name=(value, allowed)`` must have its value among the allowed ones."""
    for name, (value, allowed) in named.items():
        if value not in allowed:
            raise ValueError(f"unknown {name} {value!r}; allowed: {', '.join(allowed)}")


def check_numpy_backend(gmm_backend: str, covariance_type: str, n_init: int) -> None:
    """Our EM fits full covariances with one init; the rest needs scikit-learn."""
    if gmm_backend == "numpy" and (covariance_type != "full" or n_init != 1):
        raise ValueError(
            "gmm_backend='numpy' fits full covariances with one EM init; use "
            "gmm_backend='sklearn' for other covariance types or n_init > 1"
        )


def check_em_tolerances(tol: Any, reg_covar: Any) -> tuple[float, float]:
    """``(tol, reg_covar)`` as floats, ``tol > 0`` and ``reg_covar >= 0``."""
    if not float(tol) > 0 or not float(reg_covar) >= 0:
        raise ValueError(
            f"need tol > 0 and reg_covar >= 0, got tol={tol!r}, reg_covar={reg_covar!r}"
        )
    return float(tol), float(reg_covar)


def check_raw_task_bounds(task_space: TaskSpace) -> None:
    """Task bounds usable as raw working coordinates (``normalize_tasks=False``)."""
    reach = float(np.max(np.abs(np.concatenate([task_space.low, task_space.high]))))
    if reach > RAW_TASK_LIMIT:
        raise ValueError(
            f"normalize_tasks=False needs task bounds within +-{RAW_TASK_LIMIT:g} (squared "
            f"distances must stay finite), got {task_space!r}; use normalize_tasks=True"
        )


def check_reward_range(reward_range: Any) -> tuple[float, float] | None:
    """``(low, high)`` finite with a finite width, or ``None``."""
    if reward_range is None:
        return None
    try:
        lo, hi = (float(v) for v in reward_range)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"reward_range must be a pair (low, high), got {reward_range!r}") from exc
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi and np.isfinite(hi - lo)):
        raise ValueError(
            f"reward_range needs finite low < high with a finite width high - low, "
            f"got {reward_range!r}"
        )
    return lo, hi
