"""Parameter checks and the reward scaling shared by the baseline teachers (RIAC, Covar-GMM).

Each check raises ``ValueError`` naming the parameter, the value and what is allowed.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

__all__ = ["check_flag", "check_real", "scale_reward"]


def check_real(
    name: str, value: Any, *, low: float, high: float = math.inf, open_low: bool = False
) -> float:
    """``value`` as a finite float in ``[low, high]`` (``(low, high]`` with ``open_low``); bools,
    strings and other non-real values are refused, not converted."""
    interval = f"{'(' if open_low else '['}{low!r}, {high!r}]"
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number in {interval}, got {value!r}")
    out = float(value)
    if not (math.isfinite(out) and low <= out <= high) or (open_low and out == low):
        raise ValueError(f"{name} must be a finite number in {interval}, got {value!r}")
    return out


def check_flag(name: str, value: Any) -> bool:
    """``value`` as a bool (only ``True`` / ``False`` accepted)."""
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def scale_reward(reward: float, reward_range: tuple[float, float] | None) -> float:
    """``reward`` mapped linearly from ``reward_range`` onto [0, 1] and clipped (as the original
    teacher controller does), or unchanged when ``reward_range`` is ``None``."""
    if reward_range is None:
        return reward
    lo, hi = reward_range
    return min(max((reward - lo) / (hi - lo), 0.0), 1.0)
