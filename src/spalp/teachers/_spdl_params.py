"""Checks of the SPDL teacher's constructor parameters (vectors, standard deviations, schedule).

Each raises ``ValueError`` naming the parameter, the value it got and what it allows.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from spalp.schema import check_int
from spalp.tasks import TaskSpace

__all__ = ["STD_RANGE_LIMITS", "check_std_scale", "check_update_every", "check_vector",
           "or_default"]  # fmt: skip

#: Standard deviations (target, initial, lower bound) must lie within these multiples of their
#: dimension's range: ratios of two of them, and gaps of means over them, then stay below 1e100,
#: so the KL divergences and log-densities (which square them) cannot overflow.
STD_RANGE_LIMITS = (1e-50, 1e50)


def check_update_every(value: Any) -> int | None:
    """``update_every``: ``None`` (iterations end at ``end_iteration()``) or an int >= 1
    (episodes per iteration); bools, floats and strings are refused."""
    if value is None:
        return None
    try:
        return check_int("update_every", value)
    except ValueError:
        raise ValueError(
            "update_every must be None (an iteration ends at each end_iteration() call of the "
            f"learner) or an integer >= 1 (episodes per iteration), got {value!r}"
        ) from None


def check_vector(
    name: str, value: Any, space: TaskSpace, *, inside: bool = False
) -> tuple[float, ...] | None:
    """``value`` (``None``, or one finite real per dimension: inside the bounds with ``inside``,
    else > 0) as a tuple of floats."""
    d = space.dim
    what = "inside the task bounds" if inside else "> 0"
    message = f"{name} must be None or {d} finite numbers {what} (one per task dimension)"
    if value is None:
        return None
    if isinstance(value, np.ndarray):
        items = value.tolist() if value.ndim == 1 and value.dtype.kind in "iuf" else None
    elif isinstance(value, list | tuple):
        items = list(value)
    else:
        items = None
    if items is None or len(items) != d:
        raise ValueError(f"{message}, got {value!r}")
    for item in items:
        if isinstance(item, bool | np.bool_) or not isinstance(item, numbers.Real):
            raise ValueError(f"{message}, got {value!r}")
    try:
        out = np.array([float(v) for v in items])
    except OverflowError:
        raise ValueError(f"{message}, got {value!r}") from None
    ok = np.isfinite(out) & ((out >= space.low) & (out <= space.high) if inside else out > 0)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        low, high, got = float(space.low[i]), float(space.high[i]), float(out[i])
        bounds = f", allowed [{low!r}, {high!r}]" if inside else ""
        raise ValueError(
            f"{message}, got {value!r}: dimension {i} ({space.names[i]}) is {got!r}{bounds}"
        )
    return tuple(out.tolist())


def check_std_scale(name: str, std: np.ndarray, space: TaskSpace) -> None:
    """Standard deviations within :data:`STD_RANGE_LIMITS` times their dimension's range (the
    limits are 0 and inf where those products underflow or overflow)."""
    width = space.high - space.low
    with np.errstate(over="ignore", under="ignore"):
        low, high = width * STD_RANGE_LIMITS[0], width * STD_RANGE_LIMITS[1]
    bad = np.flatnonzero((std < low) | (std > high))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{name} must lie within {STD_RANGE_LIMITS[0]:g} to {STD_RANGE_LIMITS[1]:g} times "
            f"the range of its dimension (so that the KL divergences and densities of SPDL stay "
            f"finite), got {std.tolist()}: dimension {i} ({space.names[i]}) is {float(std[i])!r}, "
            f"allowed [{float(low[i])!r}, {float(high[i])!r}]"
        )


def or_default(value: tuple[float, ...] | None, default: np.ndarray, name: str) -> np.ndarray:
    """``value`` as an array, or the generic ``default`` (which must not underflow to 0)."""
    if value is not None:
        return np.array(value)
    if not (default > 0.0).all() and not name.endswith("mean"):
        raise ValueError(
            f"the task space is too narrow for the default {name} (it rounds to 0); pass {name}"
        )
    return np.array(default, dtype=np.float64)
