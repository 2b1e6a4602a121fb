"""Validation of the values of a teacher state and of fitted mixtures.

Every check raises ``ValueError`` naming the field and what is wrong with it; the teachers turn it
into :class:`~spalp.teachers.base.TeacherStateError` (with the file name when there is one).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = [
    "check_pcg64_state",
    "check_selected_score",
    "get_bool",
    "get_float_array",
    "get_int",
    "get_real",
    "mixture_problem",
]

# Fitted mixture weights sum to 1 up to round-off.
_WEIGHT_SUM_TOL = 1e-8


def _where(name: str, where: str) -> str:
    return f"{where} {name!r}" if where else repr(name)


def get_float_array(
    values: Mapping[str, Any],
    name: str,
    shape: tuple[int | None, ...],
    *,
    where: str = "array",
    finite: bool = True,
) -> np.ndarray:
    """``values[name]`` as a native float64 array of ``shape`` (``None``: any length).

    Raises ``ValueError`` if it is missing, not a float64 ndarray (either byte order), of another
    shape, or (with ``finite``) holds NaN or infinity.
    """
    label = _where(name, where)
    if name not in values:
        raise ValueError(f"{label} is missing")
    arr = values[name]
    if not isinstance(arr, np.ndarray):
        raise ValueError(f"{label} must be a numpy array, got {type(arr).__name__}")
    if arr.dtype.kind != "f" or arr.dtype.itemsize != 8:
        raise ValueError(f"{label} must have dtype float64, got {arr.dtype}")
    if arr.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(arr.shape, shape, strict=True)
    ):
        expected = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{label} must have shape {expected}, got {arr.shape}")
    arr = np.asarray(arr, dtype=np.float64)
    if finite and not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"{label} must be finite; entry {tuple(int(i) for i in bad)} is {arr[tuple(bad)]!r}"
        )
    return arr


def get_int(values: Mapping[str, Any], name: str, *, minimum: int = 0, where: str = "") -> int:
    """``values[name]``, which must be an integer (not a bool) ``>= minimum``."""
    label = _where(name, where or "value")
    if name not in values:
        raise ValueError(f"{label} is missing")
    value = values[name]
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{label} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{label} must be >= {minimum}, got {value!r}")
    return int(value)


def get_bool(values: Mapping[str, Any], name: str, *, where: str = "", default: Any = None) -> bool:
    """``values[name]`` (``default`` if missing and not ``None``), which must be a bool."""
    label = _where(name, where or "value")
    if name not in values:
        if default is None:
            raise ValueError(f"{label} is missing")
        return bool(default)
    value = values[name]
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{label} must be true or false, got {value!r}")
    return bool(value)


def get_real(values: Mapping[str, Any], name: str, *, where: str = "") -> float:
    """``values[name]`` as a float (any real number, NaN and infinity included; not a bool)."""
    label = _where(name, where or "value")
    if name not in values:
        raise ValueError(f"{label} is missing")
    value = values[name]
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{label} must be a number, got {value!r}")
    try:
        return float(value)
    except OverflowError as exc:
        raise ValueError(f"{label} is out of the float range: {value!r}") from exc


_PCG64_KEYS = {"bit_generator", "state", "has_uint32", "uinteger"}


def check_pcg64_state(state: Any, where: str = "'rng'") -> dict[str, Any]:
    """``state``, if it is the state of a PCG64 generator as ``bit_generator.state`` gives it.

    The keys are exactly numpy's; ``state`` and ``inc`` are integers in [0, 2**128) and the
    increment is odd (numpy always makes it so; an even one is no PCG stream); ``has_uint32``
    is 0 or 1 and ``uinteger`` (the buffered half of a 64-bit draw, kept stale once used, so any
    value goes with ``has_uint32 = 0``) in [0, 2**32). ``ValueError`` naming the field otherwise.
    """
    if not isinstance(state, Mapping) or state.get("bit_generator") != "PCG64":
        raise ValueError(f"{where} must be the state of a PCG64 generator, got {state!r:.200}")
    if set(state) != _PCG64_KEYS:
        raise ValueError(
            f"{where} must have exactly the keys {sorted(_PCG64_KEYS)}, got {sorted(state)}"
        )
    inner = state["state"]
    if not isinstance(inner, Mapping) or set(inner) != {"state", "inc"}:
        raise ValueError(
            f"{where} field 'state' must be an object with the keys 'inc' and 'state', got "
            f"{inner!r:.200}"
        )

    def integer(value: Any, label: str, bits: int) -> int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ValueError(f"{where} field {label!r} must be an integer, got {value!r:.100}")
        if not 0 <= value < 1 << bits:
            raise ValueError(f"{where} field {label!r} must be in [0, 2**{bits}), got {value!r}")
        return int(value)

    integer(inner["state"], "state.state", 128)
    if integer(inner["inc"], "state.inc", 128) % 2 == 0:
        raise ValueError(
            f"{where} field 'state.inc' must be odd (a PCG64 increment), got {inner['inc']!r}"
        )
    integer(state["has_uint32"], "has_uint32", 1)  # 0 or 1
    integer(state["uinteger"], "uinteger", 32)
    return dict(state)


def check_selected_score(
    scores: np.ndarray, k: int, expected: float, rows: int, where: str = "array 'gmm_scores'"
) -> None:
    """The candidates' ``(k, criterion)`` rows of a saved mixture, as the fit wrote them: in
    increasing order of k, none with more components than the ``rows`` the fit saw, and the
    selected candidate's criterion equal to ``expected``, the value its saved log-likelihood
    gives. (A candidate may be missing: fits leave out the unusable ones.)"""
    ks = scores[:, 0]
    if not (np.diff(ks) > 0).all():
        raise ValueError(f"{where} must list the candidates in increasing k, got {ks.tolist()}")
    if ks.max() > rows:
        raise ValueError(
            f"{where} names a candidate of k = {ks.max():g} components, the fit saw {rows} rows"
        )
    got = float(scores[ks == k, 1][0])
    if got != expected:
        raise ValueError(
            f"{where}: the saved mixture's criterion {got!r} (k = {k}) is not the "
            f"{expected!r} that its log-likelihood (scalar 'gmm_log_likelihood') gives on "
            f"{rows} rows"
        )


def _covariance_problem(covariances: np.ndarray) -> str | None:
    """Why ``(k, D, D)`` finite covariances are not positive definite, or ``None``.

    Like the sampler, the test reads the lower triangle (a Cholesky factorisation); round-off
    asymmetry of fitted covariances is harmless and not checked.
    """
    try:
        np.linalg.cholesky(covariances)
    except np.linalg.LinAlgError:
        for j, cov in enumerate(covariances):
            try:
                np.linalg.cholesky(cov)
            except np.linalg.LinAlgError:
                return f"covariance of component {j} is not positive definite"
    return None


def mixture_problem(
    weights: np.ndarray,
    means: np.ndarray,
    covariances: np.ndarray,
    log_likelihood: float,
    n_features: int,
) -> str | None:
    """Why a mixture cannot be used, or ``None`` if it can.

    Usable: ``k >= 1`` weights, finite, non-negative, summing to 1; finite ``(k, D)`` means and
    ``(k, D, D)`` positive definite covariances (``D = n_features``); a finite
    log-likelihood.
    """
    weights, means, covariances = (np.asarray(a) for a in (weights, means, covariances))
    k, dim = len(weights), n_features
    if weights.shape != (k,) or k < 1:
        return f"weights have shape {weights.shape}, expected (k,) with k >= 1"
    if means.shape != (k, dim):
        return f"means have shape {means.shape}, expected ({k}, {dim})"
    if covariances.shape != (k, dim, dim):
        return f"covariances have shape {covariances.shape}, expected ({k}, {dim}, {dim})"
    for label, arr in (("weights", weights), ("means", means), ("covariances", covariances)):
        if not np.isfinite(arr).all():
            return f"{label} are not all finite"
    if (weights < 0).any() or abs(float(weights.sum()) - 1.0) > _WEIGHT_SUM_TOL:
        return f"weights must be non-negative and sum to 1, got sum {float(weights.sum())!r}"
    if not (isinstance(log_likelihood, numbers.Real) and math.isfinite(log_likelihood)):
        return f"log-likelihood must be finite, got {log_likelihood!r}"
    return _covariance_problem(covariances)
