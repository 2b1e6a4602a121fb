"""Parameter checks of :class:`spalp.teachers.ALPGMM` (and SPALP), each naming the value.

Module-level so that the teacher's constructor stays a list of assignments.
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from spalp.schema import check_int
from spalp.tasks import TaskSpace

__all__ = [
    "ALP_SCALES",
    "GRID_CELLS_DEFAULT",
    "LADDER_FLOOR_DEFAULT",
    "MAX_GRID_CELLS",
    "MEMORIES",
    "OUT_OF_RANGE",
    "RAW_TASK_LIMIT",
    "SmallFitWindowWarning",
    "check_choices",
    "check_em_tolerances",
    "check_fraction",
    "check_k_range",
    "check_ladder",
    "check_memory",
    "check_numpy_backend",
    "check_raw_task_bounds",
    "check_reward_bound",
    "check_reward_range",
    "warn_small_window",
]

#: What to do with a reward outside ``reward_range``.
OUT_OF_RANGE = ("clip", "error")
#: How the ALP column of a fit is scaled before the EM (``"none"``: as computed).
ALP_SCALES = ("none", "max", "std")
#: Where the nearest earlier neighbour is looked for: the whole history or the task's grid cell.
MEMORIES = ("global", "grid")
#: Cells per task dimension of ``memory="grid"`` unless told otherwise, and the most allowed.
GRID_CELLS_DEFAULT = 4
MAX_GRID_CELLS = 1024
#: SPALP's lowest ladder bound unless told otherwise: the lowest r_b of the paper's grid.
LADDER_FLOOR_DEFAULT = -0.9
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


def _is_real(value: Any) -> bool:
    """A real number (not a bool, a string or another object that ``float()`` would convert)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def _real(name: str, value: Any, allowed: str) -> float:
    """``value`` as a float if it is a real number (``ValueError`` saying ``allowed`` if not, or
    if it is too large for a float)."""
    try:
        if _is_real(value):
            return float(value)
    except OverflowError:
        pass
    raise ValueError(f"{name} must be a real number {allowed}, got {value!r}")


def check_fraction(name: str, value: Any) -> float:
    """``value`` as a float in [0, 1] (a real number: not a bool or a string)."""
    number = _real(name, value, "in [0, 1]")
    if not 0.0 <= number <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    return number


def _pair(name: str, value: Any, what: str) -> list[Any]:
    """``value`` as a list of two items: a list, tuple or 1-D array of length 2 (a string, a
    mapping or a set is refused, not iterated)."""
    ok = isinstance(value, list | tuple) or (isinstance(value, np.ndarray) and value.ndim == 1)
    if not ok or len(value) != 2:
        raise ValueError(f"{name} must be a pair {what}, got {value!r}")
    return list(value)


def check_k_range(k_range: Any) -> tuple[int, int]:
    """``(min, max)`` numbers of Gaussians, integers with ``1 <= min <= max`` (integral floats
    such as 3.0 are accepted, as always; 2.7, bools and strings are refused)."""
    what = "(min, max) of integers with 1 <= min <= max"
    for k in _pair("k_range", k_range, what):
        integral = isinstance(k, numbers.Integral) or (
            _is_real(k) and math.isfinite(k) and float(k).is_integer()
        )
        if not _is_real(k) or not integral:
            raise ValueError(f"k_range must be a pair {what}, got {k_range!r} ({k!r} is not an "
                             "integer)")  # fmt: skip
    k_lo, k_hi = (int(k) for k in k_range)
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
    """``(tol, reg_covar)`` as finite floats, ``tol > 0`` and ``reg_covar >= 0`` (an infinite
    ``reg_covar`` would make every candidate mixture unusable)."""
    tol_f = _real("tol", tol, "> 0 (finite)")
    reg_f = _real("reg_covar", reg_covar, ">= 0 (finite)")
    if not (0.0 < tol_f < math.inf and 0.0 <= reg_f < math.inf):
        raise ValueError(
            f"need tol > 0 and reg_covar >= 0, both finite, got tol={tol!r}, "
            f"reg_covar={reg_covar!r}"
        )
    return tol_f, reg_f


def check_raw_task_bounds(task_space: TaskSpace) -> None:
    """Task bounds usable as raw working coordinates (``normalize_tasks=False``)."""
    reach = float(np.max(np.abs(np.concatenate([task_space.low, task_space.high]))))
    if reach > RAW_TASK_LIMIT:
        raise ValueError(
            f"normalize_tasks=False needs task bounds within +-{RAW_TASK_LIMIT:g} (squared "
            f"distances must stay finite), got {task_space!r}; use normalize_tasks=True"
        )


def check_reward_range(reward_range: Any) -> tuple[float, float] | None:
    """``(low, high)`` real numbers (not bools or strings), finite with a finite width, or
    ``None``."""
    if reward_range is None:
        return None
    what = "(low, high) of finite real numbers"
    pair = _pair("reward_range", reward_range, what)
    for v in pair:
        if not _is_real(v):
            raise ValueError(f"reward_range must be a pair {what}, got {reward_range!r} ({v!r} "
                             "is not a real number)")  # fmt: skip
    try:
        lo, hi = (float(v) for v in pair)
    except OverflowError as exc:
        raise ValueError(f"reward_range must be a pair {what}, got {reward_range!r}") from exc
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi and np.isfinite(hi - lo)):
        raise ValueError(
            f"reward_range needs finite low < high with a finite width high - low, "
            f"got {reward_range!r}"
        )
    return lo, hi


def check_memory(memory: Any, grid_cells: Any, region_history: Any) -> tuple[int, int | None]:
    """``(grid_cells, region_history)`` checked against ``memory`` (see :data:`MEMORIES`).

    Both only apply to ``memory="grid"``: a ``region_history`` or a non-default ``grid_cells``
    with the global memory is refused rather than silently ignored.
    """
    check_choices(memory=(memory, MEMORIES))
    cells = check_int("grid_cells", grid_cells, le=MAX_GRID_CELLS)
    capacity = None if region_history is None else check_int("region_history", region_history)
    if memory == "global" and (capacity is not None or cells != GRID_CELLS_DEFAULT):
        raise ValueError(
            f"grid_cells={grid_cells!r} and region_history={region_history!r} apply to "
            "memory='grid' only (memory='global' has one history; cap it with max_history)"
        )
    return cells, capacity


def _optional_real(name: str, value: Any, low: float, high: float) -> float | None:
    """``value`` as a float in the open interval ``(low, high)``, or ``None``; a real number
    only (bools, strings and other objects are refused, not converted)."""
    if value is None:
        return None
    if not _is_real(value):
        raise ValueError(f"{name} must be a number in ({low:g}, {high:g}), got {value!r}")
    try:
        number = float(value)
    except OverflowError as exc:
        raise ValueError(f"{name} must be a number in ({low:g}, {high:g}), got {value!r}") from exc
    if not low < number < high:
        raise ValueError(f"{name} must be in ({low:g}, {high:g}) (open interval), got {value!r}")
    return number


def check_reward_bound(reward_bound: Any) -> float:
    """SPALP's ``reward_bound``: a real number (not a string or a bool) in (-1, 0)."""
    bound = _optional_real("reward_bound", reward_bound, -1.0, 0.0)
    if bound is None:
        raise ValueError(f"reward_bound must be a number in (-1, 0), got {reward_bound!r}")
    return bound


def check_ladder(
    reward_bound: float, step: Any, factor: Any, floor: Any
) -> tuple[float | None, float | None, float]:
    """SPALP's ladder ``(ladder_step, ladder_factor, ladder_floor)``: at most one of a step in
    (0, 1) and a factor in (0, 1), and a floor in (-1, 0) below ``reward_bound`` when either is
    given (a non-default floor without a ladder is refused)."""
    step = _optional_real("ladder_step", step, 0.0, 1.0)
    factor = _optional_real("ladder_factor", factor, 0.0, 1.0)
    low = _optional_real("ladder_floor", floor, -1.0, 0.0)
    if low is None:
        raise ValueError(f"ladder_floor must be a number in (-1, 0), got {floor!r}")
    if step is not None and factor is not None:
        raise ValueError(
            f"ladder_step={step!r} and ladder_factor={factor!r} are two ladders; give one of them"
        )
    if step is None and factor is None:
        if low != LADDER_FLOOR_DEFAULT:
            raise ValueError(
                f"ladder_floor={floor!r} applies to a ladder only; give ladder_step or "
                "ladder_factor too"
            )
    elif not low < reward_bound:
        raise ValueError(
            f"ladder_floor must be below reward_bound={reward_bound!r} (the ladder's first rung), "
            f"got {floor!r}"
        )
    return step, factor, low
