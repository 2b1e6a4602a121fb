"""Bounded continuous task spaces.

A task is a point of a box ``[low, high]`` in ``d`` dimensions, in the units of the environment
(for example stump height in metres). Teachers work internally in the unit cube ``[0, 1]^d``;
:class:`TaskSpace` maps between the two and validates tasks coming from the outside.
:meth:`TaskSpace.from_box` and :meth:`TaskSpace.to_box` convert to and from ``gymnasium.spaces.Box``
(Gymnasium is imported only by those two methods).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from spalp.schema import check_int

__all__ = ["TaskSpace"]

# Tasks this far outside the bounds (relative to the width of the box) are accepted and clipped:
# they come from float round-off in unit <-> task conversions, not from a caller's mistake.
_BOUNDS_RTOL = 1e-9


class TaskSpace:
    """The box ``[low, high]`` of ``d`` task parameters.

    Parameters
    ----------
    low, high:
        Lower and upper bounds, array-like of shape ``(d,)`` (a scalar means ``d = 1``).
        They must be real numbers (strings, bools, ``None`` and complex numbers are refused, not
        converted), finite and ``low < high`` in every dimension, with a finite width
        ``high - low`` (so tasks map to the unit cube and back without overflow).
    names:
        Optional names of the ``d`` parameters, used in error messages, plots and tables: a
        sequence (list, tuple, 1-D array) of ``d`` distinct non-empty strings; a string itself is
        refused (it is not split into characters).
    """

    def __init__(self, low: ArrayLike, high: ArrayLike, names: Sequence[str] | None = None):
        low_arr = np.atleast_1d(_bound_array(low, "low"))
        high_arr = np.atleast_1d(_bound_array(high, "high"))
        if low_arr.ndim != 1 or high_arr.ndim != 1:
            raise ValueError(
                f"TaskSpace bounds must be 1-D, got low of shape {low_arr.shape} and high of "
                f"shape {high_arr.shape}"
            )
        if low_arr.shape != high_arr.shape:
            raise ValueError(
                f"TaskSpace bounds must have the same shape, got low {low_arr.shape} and "
                f"high {high_arr.shape}"
            )
        if low_arr.size == 0:
            raise ValueError("TaskSpace needs at least one dimension, got empty bounds")
        if not (np.all(np.isfinite(low_arr)) and np.all(np.isfinite(high_arr))):
            raise ValueError(f"TaskSpace bounds must be finite, got low={low_arr}, high={high_arr}")
        bad = np.flatnonzero(~(low_arr < high_arr))
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"TaskSpace needs low < high in every dimension; dimension {i} has "
                f"low={float(low_arr[i])!r} >= high={float(high_arr[i])!r}"
            )
        with np.errstate(over="ignore"):
            wide = np.flatnonzero(~np.isfinite(high_arr - low_arr))
        if wide.size:
            i = int(wide[0])
            raise ValueError(
                f"TaskSpace needs a finite width high - low in every dimension; dimension {i} "
                f"has low={float(low_arr[i])!r}, high={float(high_arr[i])!r} (width overflows)"
            )
        if names is None:
            names_t = tuple(f"x{i}" for i in range(low_arr.size))
        else:
            names_t = _check_names(names)
            if len(names_t) != low_arr.size:
                raise ValueError(
                    f"TaskSpace got {len(names_t)} names for {low_arr.size} dimensions: {names_t}"
                )
        low_arr.setflags(write=False)
        high_arr.setflags(write=False)
        self.low = low_arr
        self.high = high_arr
        self.names = names_t
        self._width = high_arr - low_arr

    @property
    def dim(self) -> int:
        """Number of task parameters ``d``."""
        return int(self.low.size)

    @classmethod
    def unit(cls, dim: int, names: Sequence[str] | None = None) -> TaskSpace:
        """The unit cube ``[0, 1]^dim``."""
        dim = check_int("dim", dim, ge=1)
        return cls(np.zeros(dim), np.ones(dim), names=names)

    @classmethod
    def from_box(cls, box: Any, names: Sequence[str] | None = None) -> TaskSpace:
        """The task space of a ``gymnasium.spaces.Box``.

        Parameters
        ----------
        box:
            A 1-D Box of shape ``(d,)`` with a floating-point dtype and finite bounds
            (``low < high`` in every dimension). The bounds are converted to float64 exactly, so a
            float32 Box gives the float32 values of its bounds.
        names:
            Optional names of the ``d`` parameters (a Box has none).

        Notes
        -----
        Raises ``TypeError`` if ``box`` is not a Gymnasium Box and ``ValueError`` if it is not 1-D,
        not floating-point or not bounded. Gymnasium is imported only here (and in :meth:`to_box`).
        """
        box_cls = _gymnasium_box_class(required=False)
        if box_cls is None or not isinstance(box, box_cls):
            raise TypeError(
                f"TaskSpace.from_box needs a gymnasium.spaces.Box, got {type(box).__name__}: "
                f"{box!r}"
            )
        if len(box.shape) != 1:
            raise ValueError(f"TaskSpace.from_box needs a 1-D Box, got shape {box.shape}: {box!r}")
        if np.dtype(box.dtype).kind != "f":
            raise ValueError(
                f"TaskSpace.from_box needs a floating-point Box (teachers draw continuous tasks), "
                f"got dtype {box.dtype}: {box!r}"
            )
        low = np.asarray(box.low, dtype=np.float64)
        high = np.asarray(box.high, dtype=np.float64)
        unbounded = np.flatnonzero(~(np.isfinite(low) & np.isfinite(high)))
        if unbounded.size:
            i = int(unbounded[0])
            raise ValueError(
                f"TaskSpace.from_box needs finite bounds; dimension {i} of the Box has "
                f"low={float(low[i])!r}, high={float(high[i])!r}"
            )
        return cls(low, high, names=names)

    def to_box(self, dtype: Any = np.float64) -> Any:
        """This space as a ``gymnasium.spaces.Box`` of shape ``(d,)`` (imports Gymnasium).

        Parameters
        ----------
        dtype:
            A floating-point dtype for the Box. The default float64 keeps the bounds exact; with
            float32 they are rounded to the nearest float32, so a float64 task on a bound may fall
            just outside the Box (build the space with :meth:`from_box` of that Box instead).

        Notes
        -----
        Raises ``ValueError`` for a non-floating dtype or bounds that overflow it, ``ImportError``
        when Gymnasium is not installed.
        """
        try:
            np_dtype = np.dtype(dtype)
        except TypeError as exc:
            raise ValueError(f"to_box needs a floating-point dtype, got {dtype!r}") from exc
        if np_dtype.kind != "f":
            raise ValueError(f"to_box needs a floating-point dtype, got {np_dtype}")
        with np.errstate(over="ignore"):
            low, high = self.low.astype(np_dtype), self.high.astype(np_dtype)
        if not (np.isfinite(low).all() and np.isfinite(high).all() and (low < high).all()):
            raise ValueError(
                f"the bounds low={self.low.tolist()}, high={self.high.tolist()} do not fit "
                f"dtype {np_dtype} (they overflow or collapse)"
            )
        box_cls = _gymnasium_box_class(required=True)
        return box_cls(low=low, high=high, dtype=np_dtype)

    # ------------------------------------------------------------------ validation
    def check(self, task: ArrayLike, *, what: str = "task") -> np.ndarray:
        """Validate ``task`` and return it as a new float64 array of shape ``(d,)``.

        Raises ``ValueError`` naming the offending value, its dimension and the bounds when the task
        is not made of real numbers (strings, bools, complex numbers and ``None`` are refused, never
        converted), has the wrong shape, is not finite, or lies outside the bounds (beyond a
        relative tolerance of 1e-9 of the box width; values within it are clipped onto the
        bounds).
        """
        # Fast path for the common case (a float64 task inside the box; NaN fails the comparisons).
        if (
            type(task) is np.ndarray
            and task.dtype == np.float64
            and task.shape == self.low.shape
            and (self.low <= task).all()
            and (task <= self.high).all()
        ):
            return task.copy()
        arr = self._as_float_array(task, what)
        if arr.ndim == 0 and self.dim == 1:
            arr = arr.reshape(1)
        if arr.shape != (self.dim,):
            raise ValueError(f"{what} must have shape ({self.dim},), got shape {arr.shape}")
        finite = np.isfinite(arr)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            raise ValueError(
                f"{what} must be finite; dimension {i} ({self.names[i]}) is {float(arr[i])!r}"
            )
        tol = _BOUNDS_RTOL * self._width
        out = np.flatnonzero((arr < self.low - tol) | (arr > self.high + tol))
        if out.size:
            i = int(out[0])
            raise ValueError(
                f"{what} is outside the task space: dimension {i} ({self.names[i]}) is "
                f"{float(arr[i])!r}, allowed [{float(self.low[i])!r}, {float(self.high[i])!r}]"
            )
        np.clip(arr, self.low, self.high, out=arr)
        return arr

    def _as_float_array(self, task: ArrayLike, what: str) -> np.ndarray:
        """``task`` as a new float64 array, if it holds real numbers only: strings, bools,
        complex numbers, ``None``, masked entries and other objects are refused, not converted."""
        try:
            return _real_array(task)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(
                f"{what} must be numeric with shape ({self.dim},), got {_shown(task)}"
            ) from exc

    def contains(self, task: ArrayLike) -> bool:
        """Whether ``task`` passes :meth:`check`."""
        try:
            self.check(task)
        except ValueError:
            return False
        return True

    # ------------------------------------------------------------------ mappings
    def to_unit(self, task: ArrayLike) -> np.ndarray:
        """Map tasks (shape ``(..., d)``, task units) to the unit cube, without validation."""
        return (np.asarray(task, dtype=np.float64) - self.low) / self._width

    def from_unit(self, unit: ArrayLike) -> np.ndarray:
        """Map points of the unit cube (shape ``(..., d)``) to task units, clipped to the bounds."""
        task = self.low + np.asarray(unit, dtype=np.float64) * self._width
        np.maximum(task, self.low, out=task)
        return np.minimum(task, self.high, out=task)

    def sample_uniform(self, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
        """Uniform task(s): shape ``(d,)`` if ``size`` is None, else ``(size, d)``."""
        shape = (self.dim,) if size is None else (int(size), self.dim)
        return self.from_unit(rng.random(shape))

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        return {"low": self.low.tolist(), "high": self.high.tolist(), "names": list(self.names)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TaskSpace:
        try:
            return cls(data["low"], data["high"], names=data.get("names"))
        except (KeyError, TypeError, AttributeError, OverflowError) as exc:
            raise ValueError(f"not a TaskSpace description: {data!r}") from exc

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TaskSpace):
            return NotImplemented
        return (
            np.array_equal(self.low, other.low)
            and np.array_equal(self.high, other.high)
            and self.names == other.names
        )

    def __hash__(self) -> int:
        return hash((self.low.tobytes(), self.high.tobytes(), self.names))

    def __repr__(self) -> str:
        lo, hi, names = self.low.tolist(), self.high.tolist(), list(self.names)
        return f"TaskSpace(low={lo}, high={hi}, names={names})"


def _shown(value: Any) -> str:
    """``repr(value)`` for an error message, cut after 200 characters."""
    text = repr(value)
    return text if len(text) <= 200 else text[:200] + "..."


def _real_array(value: Any) -> np.ndarray:
    """``value`` as a new float64 array, if it holds real numbers only; ``TypeError`` (or
    ``ValueError`` / ``OverflowError`` from numpy) for strings, bools, complex numbers, ``None``,
    masked entries and other objects, which are refused, not converted."""
    if isinstance(value, np.ma.MaskedArray) and np.ma.is_masked(value):
        raise TypeError("masked entries")
    raw = np.asarray(value)
    if raw.dtype.kind == "O" and not all(
        isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)
        for v in raw.ravel().tolist()
    ):
        raise TypeError("not all entries are real numbers")
    if raw.dtype.kind not in "iufO":
        raise TypeError(f"dtype {raw.dtype} is not a real number type")
    return np.array(raw, dtype=np.float64)


def _bound_array(value: Any, which: str) -> np.ndarray:
    """The bound ``low`` or ``high`` (``which``) as a float64 array of real numbers."""
    try:
        return _real_array(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(
            f"TaskSpace {which} must be a real number or a 1-D sequence of real numbers "
            f"(not strings, bools or None), got {_shown(value)}"
        ) from exc


def _check_names(names: Any) -> tuple[str, ...]:
    """``names`` as a tuple of distinct non-empty strings (a string itself is refused)."""
    shown = _shown(names)
    is_sequence = isinstance(names, Sequence) or (
        isinstance(names, np.ndarray) and names.ndim == 1
    )
    if isinstance(names, str | bytes) or not is_sequence:
        raise ValueError(
            f"TaskSpace names must be a sequence (list or tuple) of strings, one per dimension, "
            f"got {shown}"
        )
    items = list(names)
    bad = [n for n in items if not isinstance(n, str) or not n]
    if bad:
        raise ValueError(
            f"TaskSpace names must be non-empty strings, got {bad[0]!r} in {shown}"
        )
    repeated = sorted({n for i, n in enumerate(items) if n in items[:i]})
    if repeated:
        raise ValueError(f"TaskSpace names must be distinct, got {repeated} repeated in {shown}")
    return tuple(str(n) for n in items)


def _gymnasium_box_class(*, required: bool) -> Any:
    """``gymnasium.spaces.Box``, imported now; ``None`` without Gymnasium unless ``required``."""
    try:
        from gymnasium.spaces import Box
    except ImportError as exc:
        if not required:
            return None
        raise ImportError(
            "TaskSpace.to_box needs gymnasium: pip install 'spalp-rl[rl]' (or gymnasium>=1.0)"
        ) from exc
    return Box
