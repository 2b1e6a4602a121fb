"""Uniform random teacher: the baseline every curriculum must beat."""

from __future__ import annotations

from typing import Any

import numpy as np

from spalp.teachers.base import Teacher
from spalp.teachers.registry import register

__all__ = ["RandomTeacher"]


@register("random", "uniform")
class RandomTeacher(Teacher):
    """Draws every task uniformly from the task space; ignores rewards (but validates them)."""

    def _sample_unit(self) -> np.ndarray:
        return self.rng_.random(self.task_space.dim)

    def _update(self, unit_task: np.ndarray, reward: float, info: dict[str, Any]) -> None:
        pass
