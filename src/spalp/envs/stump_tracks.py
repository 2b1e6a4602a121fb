"""Stump Tracks: the classic Box2D BipedalWalker on a parametric track of stumps.

The walker, its observation (24 floats), action (4 motor torques in ``[-1, 1]``), reward shaping,
termination and rendering are those of Gymnasium's ``BipedalWalker`` (this class subclasses it).
Only the terrain differs: a flat ground carrying a row of square-topped stumps whose height and
spacing are set by a two-dimensional *task*:

``task = (stump_height, obstacle_spacing)`` in ``[0, 3] x [0, 6]``, both in units of
``TERRAIN_STEP`` (14/30 m):

- every stump is one ``TERRAIN_STEP`` wide; its height is drawn from ``N(stump_height, 0.1)`` and
  floored at 0.05;
- two consecutive stumps are separated by a flat gap of ``max(obstacle_spacing, 0.01)``;
- the track is ``TERRAIN_LENGTH = 200`` steps long; the first ``TERRAIN_STARTPAD = 20`` steps are
  a flat start pad (the walker starts in its middle); the first stump's left edge sits at the end
  of the pad and stumps are laid until the finish line at ``TERRAIN_LENGTH - TERRAIN_GRASS = 190``
  steps, where the episode ends.

Registered as ``spalp/StumpTracks-v0`` (``max_episode_steps=2000``) by :mod:`spalp.envs`.

Example
-------
>>> import gymnasium as gym, spalp.envs
>>> env = gym.make("spalp/StumpTracks-v0")
>>> obs, info = env.reset(seed=0, options={"task": [1.5, 3.0]})
>>> info["task"]
array([1.5, 3. ])
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium.envs.box2d import bipedal_walker as _bw
from gymnasium.utils import EzPickle
from numpy.typing import ArrayLike

from spalp.tasks import TaskSpace

__all__ = ["DEFAULT_TASK", "StumpTracksEnv"]

TERRAIN_STEP: float = _bw.TERRAIN_STEP  # metres per terrain step (14/30)
TERRAIN_HEIGHT: float = _bw.TERRAIN_HEIGHT  # height of the flat ground, metres
TERRAIN_LENGTH: int = _bw.TERRAIN_LENGTH  # track length, terrain steps (200)
TERRAIN_STARTPAD: int = _bw.TERRAIN_STARTPAD  # flat start pad, terrain steps (20)
# The classic walker's episode ends once the hull passes this x (terrain steps): no stumps beyond.
FINISH_LINE: int = _bw.TERRAIN_LENGTH - _bw.TERRAIN_GRASS

STUMP_HEIGHT_STD = 0.1  # std of each stump's height around the task's stump_height, steps
MIN_STUMP_HEIGHT = 0.05  # floor on a stump's height, steps
MIN_SPACING = 0.01  # floor on the flat gap between two stumps, steps
STUMP_WIDTH = 1.0  # steps

#: Task used when neither the constructor, :meth:`StumpTracksEnv.set_task` nor ``reset`` set one:
#: the easiest corner of the task space (tiny stumps, far apart).
DEFAULT_TASK = (0.0, 6.0)

_STUMP_COLORS = ((255, 255, 255), (153, 153, 153))  # fill, outline (as the classic's obstacles)
_GROUND_COLORS = ((76, 255, 76), (76, 204, 76))  # alternating edge colours, as the classic


class StumpTracksEnv(_bw.BipedalWalker):
    """BipedalWalker on a track of stumps whose height and spacing are the task.

    Parameters
    ----------
    render_mode:
        ``None``, ``"rgb_array"`` (``render()`` returns a ``(400, 600, 3)`` uint8 frame) or
        ``"human"``.
    task:
        Initial task ``(stump_height, obstacle_spacing)`` in TERRAIN_STEP units, within
        :attr:`TASK_SPACE`; ``None`` means :data:`DEFAULT_TASK` ``(0, 6)``.

    Notes
    -----
    The task in force can be changed with :meth:`set_task` (applies at the next reset) or with
    ``reset(options={"task": task})`` (applies to this reset and stays in force for later ones).
    ``info["task"]`` (float64 array of shape ``(2,)``) reports it from ``reset`` and ``step``.

    After each reset, :attr:`stumps_` holds the generated obstacles: a float64 array of shape
    ``(n_stumps, 2)`` whose columns are the x position of each stump's left edge and its height,
    both in TERRAIN_STEP units (multiply by :data:`TERRAIN_STEP` for metres; x is measured from the
    track's left end).

    Randomness: the stump heights come from a generator seeded by one draw of the env's
    ``np_random``, so ``reset(seed=s)`` with the same task gives the same terrain and, with the same
    actions, the same episode. Because that draw is the only terrain-related use of ``np_random``,
    the initial push and the clouds for a given seed do not depend on the task.
    """

    TASK_SPACE: ClassVar[TaskSpace] = TaskSpace(
        [0.0, 0.0], [3.0, 6.0], names=("stump_height", "obstacle_spacing")
    )

    def __init__(self, render_mode: str | None = None, task: ArrayLike | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        initial_task = self.TASK_SPACE.check(DEFAULT_TASK if task is None else task)
        super().__init__(render_mode=render_mode, hardcore=False)
        # Re-initialise EzPickle with our own arguments so copies/pickles rebuild a StumpTracksEnv.
        EzPickle.__init__(self, render_mode, None if task is None else initial_task.tolist())
        self._task = initial_task
        self._pending_task: np.ndarray | None = None
        self.stumps_: np.ndarray = np.empty((0, 2), dtype=np.float64)

    # ------------------------------------------------------------------ task handling
    @property
    def task_space(self) -> TaskSpace:
        """The task space ``[0, 3] x [0, 6]`` (stump_height, obstacle_spacing), TERRAIN_STEPs."""
        return self.TASK_SPACE

    @property
    def task(self) -> np.ndarray:
        """The task of the current episode (a copy, float64, shape ``(2,)``)."""
        return self._task.copy()

    def set_task(self, task: ArrayLike) -> None:
        """Use ``task`` from the next :meth:`reset` on (validated now; ValueError if invalid)."""
        self._pending_task = self.TASK_SPACE.check(task)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode on a fresh track.

        ``options`` may hold ``"task"``: the task for this episode and later ones (it overrides a
        pending :meth:`set_task`). Other keys are rejected with a ValueError.
        """
        if options:
            unknown = set(options) - {"task"}
            if unknown:
                raise ValueError(
                    f"StumpTracksEnv.reset got unknown options {sorted(unknown)}; "
                    "the only allowed key is 'task'"
                )
        if options and options.get("task") is not None:
            self._task = self.TASK_SPACE.check(options["task"])
            self._pending_task = None
        elif self._pending_task is not None:
            self._task = self._pending_task
            self._pending_task = None
        obs, _ = super().reset(seed=seed)
        return obs, {"task": self._task.copy()}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(action)
        info["task"] = self._task.copy()
        return obs, float(reward), terminated, truncated, info

    # ------------------------------------------------------------------ terrain
    def _stump_layout(self, rng: np.random.Generator) -> np.ndarray:
        """Stumps for the current task: array ``(n, 2)`` of (left x, height), TERRAIN_STEPs."""
        mean_height, spacing = float(self._task[0]), float(self._task[1])
        period = STUMP_WIDTH + max(spacing, MIN_SPACING)
        # Left edges from the end of the start pad, while the whole stump is before the finish.
        n = int(np.floor((FINISH_LINE - STUMP_WIDTH - TERRAIN_STARTPAD) / period + 1e-9)) + 1
        x = TERRAIN_STARTPAD + period * np.arange(n, dtype=np.float64)
        heights = np.maximum(rng.normal(mean_height, STUMP_HEIGHT_STD, size=n), MIN_STUMP_HEIGHT)
        return np.column_stack([x, heights])

    def _generate_terrain(self, hardcore: bool) -> None:
        """Build the flat ground and the stumps (overrides the classic's random terrain).

        Called by ``BipedalWalker.reset``; ``hardcore`` is ignored (always False here).
        """
        del hardcore
        # One draw from np_random seeds the terrain, so the rest of the episode's randomness does
        # not depend on how many stumps the task asks for.
        terrain_rng = np.random.default_rng(int(self.np_random.integers(2**63)))
        self.stumps_ = self._stump_layout(terrain_rng)
        self.stumps_.setflags(write=False)

        self.terrain = []
        self.terrain_x = [i * TERRAIN_STEP for i in range(TERRAIN_LENGTH)]
        self.terrain_y = [TERRAIN_HEIGHT] * TERRAIN_LENGTH

        y0 = TERRAIN_HEIGHT
        for x_steps, h_steps in self.stumps_:
            x, w, h = x_steps * TERRAIN_STEP, STUMP_WIDTH * TERRAIN_STEP, h_steps * TERRAIN_STEP
            self.fd_polygon.shape.vertices = [(x, y0), (x + w, y0), (x + w, y0 + h), (x, y0 + h)]
            body = self.world.CreateStaticBody(fixtures=self.fd_polygon)
            body.color1, body.color2 = _STUMP_COLORS
            self.terrain.append(body)

        # Ground: one edge per terrain step, as the classic (same look, same collision layout).
        self.terrain_poly = []
        for i in range(TERRAIN_LENGTH - 1):
            edge = [
                (self.terrain_x[i], self.terrain_y[i]),
                (self.terrain_x[i + 1], self.terrain_y[i + 1]),
            ]
            self.fd_edge.shape.vertices = edge
            body = self.world.CreateStaticBody(fixtures=self.fd_edge)
            body.color1 = body.color2 = _GROUND_COLORS[i % 2]
            self.terrain.append(body)
            self.terrain_poly.append(([*edge, (edge[1][0], 0), (edge[0][0], 0)], (102, 153, 76)))
        self.terrain.reverse()
