"""A tiny task-settable probe environment for testing curriculum glue.

:class:`EchoTaskEnv` runs episodes whose length and rewards depend on the task and on the env's
seeded generator, and echoes the task in ``info["task"]``, so tests can check that every finished
episode reaches the teacher exactly once with the task it really ran with.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from spalp.tasks import TaskSpace

__all__ = ["EchoTaskEnv"]


class EchoTaskEnv(gym.Env):
    """Probe env: observation = (task, fraction of the episode done), reward = task-coded.

    Parameters
    ----------
    task_space:
        The tasks accepted (default the unit square).
    min_len, max_len:
        Episode length, steps: drawn uniformly in ``[min_len, max_len]`` at each reset from the
        env's seeded generator, so episodes of several workers end at different steps.
    report_task:
        ``False`` makes the env *not* echo ``info["task"]`` (to test the error).
    success:
        Report ``info["is_success"]`` (``task[0] > 0.5``) on the terminal step.

    Notes
    -----
    Each step's reward is ``1 + sum(task)``, so an episode's return is ``length * (1 + sum(task))``
    (exact in float64 for the small lengths used), and ``info["length"]`` gives the length.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - Gymnasium convention

    def __init__(
        self,
        task_space: TaskSpace | None = None,
        min_len: int = 1,
        max_len: int = 5,
        report_task: bool = True,
        success: bool = False,
    ):
        self.task_space = task_space if task_space is not None else TaskSpace.unit(2)
        if not 1 <= min_len <= max_len:
            raise ValueError(f"need 1 <= min_len <= max_len, got {min_len}, {max_len}")
        self.min_len, self.max_len = int(min_len), int(max_len)
        self.report_task, self.success = report_task, success
        d = self.task_space.dim
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(d + 1,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._task = np.array(self.task_space.low, dtype=np.float64)
        self._len = 1
        self._t = 0

    def set_task(self, task: ArrayLike) -> None:
        """Use ``task`` from the next reset on."""
        self._task = self.task_space.check(task)

    def _obs(self) -> np.ndarray:
        return np.append(self._task, self._t / self._len).astype(np.float32)

    def _info(self) -> dict[str, Any]:
        return {"task": self._task.copy()} if self.report_task else {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if options and options.get("task") is not None:
            self._task = self.task_space.check(options["task"])
        self._len = int(self.np_random.integers(self.min_len, self.max_len + 1))
        self._t = 0
        return self._obs(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._t += 1
        done = self._t >= self._len
        info = self._info()
        info["length"] = self._len
        if done and self.success:
            info["is_success"] = bool(self._task[0] > 0.5)
        return self._obs(), float(1.0 + self._task.sum()), done, False, info
