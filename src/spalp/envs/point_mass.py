"""Klink et al.'s contextual point mass (SPDL, NeurIPS 2020), in numpy only.

A point mass starts at ``(x, y) = (0, 3)`` at rest and must reach the goal ``(0, -3)`` through a
gate in a wall along ``y = 0``. The task (context) is ``c = (gate_position, gate_width,
friction)``: the opening spans ``|x - gate_position| <= gate_width / 2`` and ``friction`` damps
the velocity. With ``with_friction=False`` (SPDL's "point mass 2D") the task is
``(gate_position, gate_width)`` and the friction is 0.

Dynamics (per env step, 0.1 s): the action ``a = (ax, ay)`` is clipped to ``[-10, 10]``, then 10
explicit-Euler substeps of ``dt = 0.01`` s: ``acc = 1.5 a - friction * v + eps`` with
``eps ~ N(0, 0.05^2)`` per axis and substep, ``p += dt * v``, ``v += dt * acc`` (both from the
old velocity), positions clipped to ``[-4, 4]`` (velocities are not touched by the clip). A
substep that crosses ``y = 0`` outside the opening (the crossing's x found by linear
interpolation) is a crash: the state becomes ``(x_cross, 0, 0, 0)``, the remaining substeps are
skipped and the episode terminates.

Reward per step (the crash step included): ``exp(-0.6 * d)``, with ``d`` the distance (m) from
the position after the step to the goal; ``info["is_success"]`` is ``d < 0.25``, which does not
end the episode. Episodes last 100 steps (10 s): the registered ``spalp/PointMass-v0`` has a
``TimeLimit`` of 100 and the env also truncates itself after ``max_episode_steps``.

Observation (float32): ``(x, vx, y, vy)`` and, with ``observe_task=True`` (default, as the
reference's agent), the task appended. Bounds: positions +-4, the rest unbounded.

Context distributions (module functions, for teachers and evaluation): the target ``mu(c)`` is a
narrow gate far right, ``N((2.5, 0.5, 0), diag(4e-3, 3.75e-3, 2e-3)^2)``; SPDL's initial
distribution is wide, ``N((0, 4.25, 2), diag(2, 1.875, 1)^2)``; every sample is clipped to the
task bounds (so about half of the target widths are exactly 0.5).

Randomness: only the dynamics noise is random, drawn from the env's ``np_random``; a reset with
the same seed and task gives the same episode for the same actions.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from spalp.schema import check_int
from spalp.tasks import TaskSpace

__all__ = [
    "ACTION_LIMIT",
    "GOAL",
    "INITIAL_MEAN",
    "INITIAL_STD",
    "MAX_EPISODE_STEPS",
    "START",
    "STD_LOWER_BOUND",
    "TARGET_MEAN",
    "TARGET_STD",
    "TASK_SPACE",
    "TASK_SPACE_2D",
    "PointMassEnv",
    "initial_distribution",
    "sample_initial_context",
    "sample_target_context",
    "target_distribution",
    "task_space",
]

#: Context bounds (3-D): gate position (m), gate width (m), friction (1/s).
TASK_SPACE = TaskSpace([-4.0, 0.5, 0.0], [4.0, 8.0, 4.0],
                       names=("gate_position", "gate_width", "friction"))  # fmt: skip
#: Context bounds without friction (SPDL's point mass 2D, friction 0).
TASK_SPACE_2D = TaskSpace([-4.0, 0.5], [4.0, 8.0], names=("gate_position", "gate_width"))
#: Target distribution mu(c): independent Gaussians with these means and STANDARD DEVIATIONS
#: (3-D; the 2-D ones are the first two entries), clipped to the bounds.
TARGET_MEAN = np.array([2.5, 0.5, 0.0])
TARGET_STD = np.array([4e-3, 3.75e-3, 2e-3])
#: SPDL's initial context distribution (same convention).
INITIAL_MEAN = np.array([0.0, 4.25, 2.0])
INITIAL_STD = np.array([2.0, 1.875, 1.0])
#: SPDL's lower bound on the standard deviations of its context distribution.
STD_LOWER_BOUND = np.array([0.2, 0.1875, 0.1])
for _arr in (TARGET_MEAN, TARGET_STD, INITIAL_MEAN, INITIAL_STD, STD_LOWER_BOUND):
    _arr.setflags(write=False)

START = (0.0, 0.0, 3.0, 0.0)  # (x, vx, y, vy): m, m/s
GOAL = (0.0, -3.0)  # m
ACTION_LIMIT = 10.0
ACTION_GAIN = 1.5
DT = 0.01  # s per substep
N_SUBSTEPS = 10
NOISE_STD = 0.05  # of the acceleration noise, per axis and substep
POSITION_LIMIT = 4.0  # m
REWARD_DECAY = 0.6  # 1/m
SUCCESS_DISTANCE = 0.25  # m
MAX_EPISODE_STEPS = 100


def task_space(dim: int = 3) -> TaskSpace:
    """The context bounds: 3-D (with friction) or 2-D (without)."""
    if dim not in (2, 3):
        raise ValueError(f"the point mass has 2-D or 3-D contexts, got dim={dim!r}")
    return TASK_SPACE if dim == 3 else TASK_SPACE_2D


def target_distribution(dim: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """``(mean, std)`` of the target context distribution mu(c), each shape ``(dim,)``."""
    task_space(dim)
    return TARGET_MEAN[:dim].copy(), TARGET_STD[:dim].copy()


def initial_distribution(dim: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """``(mean, std)`` of SPDL's initial context distribution, each shape ``(dim,)``."""
    task_space(dim)
    return INITIAL_MEAN[:dim].copy(), INITIAL_STD[:dim].copy()


def _clipped_gaussian(
    rng: np.random.Generator, mean: np.ndarray, std: np.ndarray, n: int | None, dim: int
) -> np.ndarray:
    space = task_space(dim)
    shape = (dim,) if n is None else (check_int("n", n, ge=0), dim)
    return np.clip(mean[:dim] + std[:dim] * rng.standard_normal(shape), space.low, space.high)


def sample_target_context(
    rng: np.random.Generator, n: int | None = None, dim: int = 3
) -> np.ndarray:
    """Contexts from mu(c), clipped to the bounds: shape ``(dim,)``, or ``(n, dim)``."""
    return _clipped_gaussian(rng, TARGET_MEAN, TARGET_STD, n, dim)


def sample_initial_context(
    rng: np.random.Generator, n: int | None = None, dim: int = 3
) -> np.ndarray:
    """Contexts from SPDL's initial distribution, clipped to the bounds (shapes as above)."""
    return _clipped_gaussian(rng, INITIAL_MEAN, INITIAL_STD, n, dim)


class PointMassEnv(gymnasium.Env):
    """Steer a point mass through the gate of a wall to the goal.

    Parameters
    ----------
    render_mode: None or ``"rgb_array"`` (``render()`` returns a ``(200, 200, 3)`` uint8 frame).
    task: initial context; None samples one from mu(c) at every reset until a task is given by
        :meth:`set_task` or ``reset(options={"task": c})``.
    with_friction: 3-D contexts ``(gate_position, gate_width, friction)`` (default) or 2-D ones
        without friction (friction 0).
    observe_task: append the context to the observation (default True).
    max_episode_steps: the env truncates itself after this many steps (100, as registered).

    Notes
    -----
    ``info`` holds ``"task"`` (float64 copy of the episode's context), ``"is_success"``,
    ``"distance"`` (m, to the goal) and, from ``step``, ``"crashed"``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012 (gymnasium API)

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        task: ArrayLike | None = None,
        with_friction: bool = True,
        observe_task: bool = True,
        max_episode_steps: int = MAX_EPISODE_STEPS,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        for name, flag in (("with_friction", with_friction), ("observe_task", observe_task)):
            if not isinstance(flag, bool | np.bool_):
                raise ValueError(f"{name} must be True or False, got {flag!r}")
        self.render_mode = render_mode
        self.with_friction = bool(with_friction)
        self.observe_task = bool(observe_task)
        self.max_episode_steps = check_int("max_episode_steps", max_episode_steps, ge=1)
        self._space = task_space(3 if self.with_friction else 2)
        self.action_space = spaces.Box(-ACTION_LIMIT, ACTION_LIMIT, shape=(2,), dtype=np.float32)
        n_obs = 4 + (self._space.dim if self.observe_task else 0)
        high = np.full(n_obs, np.inf, dtype=np.float32)
        high[[0, 2]] = POSITION_LIMIT
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self._task: np.ndarray | None = None if task is None else self._space.check(task)
        self._episode_task = np.array(TARGET_MEAN[: self._space.dim])
        self._gate = (float(TARGET_MEAN[0]), 0.5 * float(TARGET_MEAN[1]), 0.0)
        self._obs_task: list[float] = self._episode_task.tolist() if self.observe_task else []
        self._state = START
        self._steps = 0
        self._done = True  # no episode before the first reset

    # ------------------------------------------------------------------ tasks
    @property
    def task_space(self) -> TaskSpace:
        """The context bounds, :data:`TASK_SPACE` (or :data:`TASK_SPACE_2D`)."""
        return self._space

    @property
    def task(self) -> np.ndarray | None:
        """The task used at the next reset (None: sampled from mu(c)); a copy."""
        return None if self._task is None else self._task.copy()

    def set_task(self, task: ArrayLike | None) -> None:
        """Use ``task`` from the next reset on (None: sample mu(c) at each reset).

        Raises ``ValueError`` if it has the wrong shape, is not finite or is out of bounds.
        """
        self._task = None if task is None else self._space.check(task)

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options={"task": c}`` sets the task (as :meth:`set_task`) first.
        Other option keys are rejected with a ValueError."""
        super().reset(seed=seed)
        if options:
            unknown = set(options) - {"task"}
            if unknown:
                raise ValueError(
                    f"PointMassEnv.reset got unknown options {sorted(unknown)}; "
                    "the only allowed key is 'task'"
                )
            if options.get("task") is not None:
                self.set_task(options["task"])
        if self._task is None:
            task = sample_target_context(self.np_random, dim=self._space.dim)
        else:
            task = self._task.copy()
        self._episode_task = task
        position, width = float(task[0]), float(task[1])
        friction = float(task[2]) if self.with_friction else 0.0
        self._gate = (position, 0.5 * width, friction)
        self._obs_task = task.tolist() if self.observe_task else []
        self._state = START
        self._steps = 0
        self._done = False
        info = {"task": task.copy(), "is_success": False, "distance": self._distance()}
        return self._obs(), info

    def step(self, action: ArrayLike) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("step() called before reset() or on a finished episode; reset first")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,), got {a.shape}: {action!r}")
        ax, ay = a.tolist()
        if not (math.isfinite(ax) and math.isfinite(ay)):
            raise ValueError(f"action must be finite, got {action!r}")
        ax = ACTION_GAIN * min(max(ax, -ACTION_LIMIT), ACTION_LIMIT)
        ay = ACTION_GAIN * min(max(ay, -ACTION_LIMIT), ACTION_LIMIT)
        noise = (NOISE_STD * self.np_random.standard_normal(2 * N_SUBSTEPS)).tolist()
        crashed = self._substeps(ax, ay, noise)
        self._steps += 1
        distance = self._distance()
        truncated = not crashed and self._steps >= self.max_episode_steps
        self._done = crashed or truncated
        info = {
            "task": self._episode_task.copy(),
            "is_success": distance < SUCCESS_DISTANCE,
            "distance": distance,
            "crashed": crashed,
        }
        return self._obs(), math.exp(-REWARD_DECAY * distance), crashed, truncated, info

    def _substeps(self, ax: float, ay: float, noise: list[float]) -> bool:
        """Integrate one env step from ``self._state``; ``ax, ay`` already scaled by the gain.
        Returns whether the mass hit the wall (then the state is ``(x_cross, 0, 0, 0)``)."""
        x, vx, y, vy = self._state
        gate, half, friction = self._gate
        lim = POSITION_LIMIT
        for i in range(N_SUBSTEPS):
            nx = x + DT * vx
            ny = y + DT * vy
            vx += DT * (ax - friction * vx + noise[2 * i])
            vy += DT * (ay - friction * vy + noise[2 * i + 1])
            nx = -lim if nx < -lim else (lim if nx > lim else nx)
            ny = -lim if ny < -lim else (lim if ny > lim else ny)
            if y >= 0.0 > ny or y <= 0.0 < ny:  # crosses the wall's line in this substep
                x_cross = x + (nx - x) * (y / (y - ny))
                if abs(x_cross - gate) > half:
                    self._state = (x_cross, 0.0, 0.0, 0.0)
                    return True
            x, y = nx, ny
        self._state = (x, vx, y, vy)
        return False

    def _distance(self) -> float:
        x, _, y, _ = self._state
        return math.hypot(x - GOAL[0], y - GOAL[1])

    def _obs(self) -> np.ndarray:
        return np.array([*self._state, *self._obs_task], dtype=np.float32)

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """A ``(200, 200, 3)`` uint8 top view (``render_mode="rgb_array"``), else None: the wall
        in black with its opening, the goal in green, the mass in red."""
        if self.render_mode != "rgb_array":
            return None
        size = 200
        scale = size / (2 * POSITION_LIMIT)  # pixels per m

        def pixel(x: float, y: float) -> tuple[int, int]:  # (row, column)
            col = int((x + POSITION_LIMIT) * scale)
            row = int((POSITION_LIMIT - y) * scale)
            return min(max(row, 0), size - 1), min(max(col, 0), size - 1)

        frame = np.full((size, size, 3), 255, dtype=np.uint8)
        gate, half, _ = self._gate
        row, _ = pixel(0.0, 0.0)
        _, left = pixel(gate - half, 0.0)
        _, right = pixel(gate + half, 0.0)
        frame[row - 1 : row + 2, :left] = 0
        frame[row - 1 : row + 2, right + 1 :] = 0
        for (x, y), colour, radius in (
            (GOAL, (0, 160, 0), 5),
            ((self._state[0], self._state[2]), (220, 0, 0), 4),
        ):
            r, c = pixel(x, y)
            frame[max(r - radius, 0) : r + radius + 1, max(c - radius, 0) : c + radius + 1] = colour
        return frame
