"""Any spalp teacher as a `Syllabus <https://github.com/RyanNavillus/Syllabus>`_ curriculum.

Needs the ``syllabus`` extra (``syllabus-rl`` 0.7, which brings pettingzoo, Ray and torch, and
whose curriculum base imports matplotlib). Two classes:

- :class:`SpalpCurriculum`, the curriculum side: a ``syllabus.core.Curriculum`` over a Syllabus
  ``BoxTaskSpace`` (the teacher's :class:`~spalp.tasks.TaskSpace` through
  :meth:`~spalp.tasks.TaskSpace.to_box`). ``sample`` draws the teacher's tasks and every finished
  episode reaches ``teacher.update(task, episode_return)``.
- :class:`SpalpTaskWrapper`, the env side: a ``syllabus.core.TaskWrapper`` that turns Syllabus's
  ``reset(new_task=...)`` into spalp's task contract, ``reset(options={"task": ...})`` and
  ``info["task"]``, for spalp's envs and any env made task-settable by
  :class:`spalp.envs.task_params.TaskParams`.

With Syllabus's multiprocessing synchronisation (the curriculum in the main process, envs in
workers, tasks and episode results travelling through its queues)::

    curriculum = make_multiprocessing_curriculum(SpalpCurriculum(teacher))
    env = GymnasiumSyncWrapper(
        SpalpTaskWrapper(task_settable_env), curriculum.task_space, curriculum.components
    )

Pairing: the sync wrapper's update thread draws a worker's next task *before* it passes the
outcome of the episode that just ended to the teacher (the same one-episode lag as
:class:`spalp.rl.vec.CurriculumVecEnv`); each episode is reported with the task the env echoed,
so tasks and returns always belong together.
"""

from __future__ import annotations

import threading
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike
from syllabus.core import Curriculum, TaskWrapper
from syllabus.task_space import BoxTaskSpace

from spalp.envs.task_params import reset_options
from spalp.rl.wrappers import check_task_echo, check_teacher
from spalp.schema import check_int
from spalp.tasks import TaskSpace
from spalp.teachers.base import check_reward

__all__ = ["SpalpCurriculum", "SpalpTaskWrapper"]


class SpalpCurriculum(Curriculum):
    """Run a spalp teacher as a Syllabus curriculum.

    Parameters
    ----------
    teacher:
        A :class:`spalp.teachers.Teacher` (anything with ``sample()``, ``update(task, reward)``
        and a ``task_space`` that is a :class:`spalp.TaskSpace`).
    task_space:
        The Syllabus ``BoxTaskSpace`` to declare. ``None`` builds
        ``BoxTaskSpace(teacher.task_space.to_box())`` (float64). A given one must have the
        teacher's bounds exactly once converted to float64 (build the teacher's space with
        ``TaskSpace.from_box(task_space.gym_space)``); tasks are then sent in its Box's dtype.

    Notes
    -----
    - ``sample(k)`` returns a list of ``k`` tasks (arrays of shape ``(d,)``, task units).
    - ``update_on_episode(episode_return, length, task, progress)`` calls
      ``teacher.update(task, episode_return)``: the teacher learns from undiscounted returns (its
      ``reward_range`` normalises them). A return that is not a finite real number, or a task
      outside the teacher's task space, raises ``ValueError`` before anything is recorded.
      ``update_task_progress`` carries no return and is only counted (``completed_tasks``), and
      step updates are not needed (``requires_step_updates`` is False).
    - Syllabus's ``CurriculumSyncWrapper`` calls ``sample`` and the updates from its own thread;
      both hold :attr:`lock`, so hold it too when you touch the teacher from elsewhere while that
      thread runs, e.g. ``with curriculum.lock: teacher.save(path)``.
    - Syllabus's per-task statistics (``record_stats``) and sampling distributions only exist for
      discrete task spaces: :meth:`log_metrics` logs ``teacher.metrics()`` instead.

    Attributes
    ----------
    teacher:
        The teacher given.
    lock:
        A ``threading.RLock`` held around every call to the teacher.
    n_updates_:
        Number of episodes reported to the teacher through this curriculum.
    """

    def __init__(self, teacher: Any, task_space: BoxTaskSpace | None = None):
        space = check_teacher(teacher, "SpalpCurriculum")
        if task_space is None:
            task_space = BoxTaskSpace(space.to_box())
        else:
            _check_same_bounds(task_space, space)
        super().__init__(task_space)
        self.teacher = teacher
        self.lock = threading.RLock()
        self.n_updates_ = 0
        self._dtype = np.dtype(task_space.gym_space.dtype)

    # ------------------------------------------------------------------ Syllabus API
    def sample(self, k: int = 1) -> list[np.ndarray]:
        """``k`` tasks from the teacher: a list of arrays of shape ``(d,)`` in task units."""
        k = check_int("SpalpCurriculum.sample k", k)
        with self.lock:
            tasks = [self.teacher.sample() for _ in range(k)]
        return [np.asarray(task).astype(self._dtype) for task in tasks]

    def update_on_episode(
        self,
        episode_return: float,
        length: int,
        task: ArrayLike,
        progress: float | bool,
        env_id: int | None = None,
    ) -> None:
        """Report an episode on ``task`` with undiscounted ``episode_return`` to the teacher.

        ``length`` (steps), ``progress`` and ``env_id`` are not used by the teacher. A return that
        is not a finite real number (a string, a bool, ``None``) or a task that is not a point of
        the teacher's task space raises ``ValueError`` before anything is recorded.
        """
        where = "SpalpCurriculum.update_on_episode"
        try:
            value = check_reward(episode_return)
        except ValueError:
            raise ValueError(
                f"{where}: episode_return must be a finite real number (strings and bools are "
                f"not numbers), got {episode_return!r}"
            ) from None
        task_arr = self.teacher.task_space.check(task, what=f"{where}: task")
        super().update_on_episode(episode_return, length, task, progress, env_id=env_id)
        with self.lock:
            self.teacher.update(task_arr, value)
            self.n_updates_ += 1

    def _sample_distribution(self) -> list[float]:
        raise NotImplementedError(
            "SpalpCurriculum samples a continuous Box task space: there is no distribution over "
            "an enumerable list of tasks (use teacher.metrics() to follow the teacher)"
        )

    def log_metrics(
        self,
        writer: Any,
        logs: list[tuple[str, float]] | None,
        step: int | None = None,
        log_n_tasks: int = 1,
    ) -> list[tuple[str, float]]:
        """Append ``("curriculum/<name>", value)`` for each ``teacher.metrics()`` item to ``logs``
        and write all of ``logs`` to ``writer`` (TensorBoard ``add_scalar`` or wandb's ``log``;
        ``None`` writes nothing). Returns ``logs``. ``log_n_tasks`` is not used."""
        del log_n_tasks
        logs = [] if logs is None else logs
        with self.lock:
            metrics = self.teacher.metrics()
        logs += [(f"curriculum/{name}", float(value)) for name, value in metrics.items()]
        if writer is not None:
            for name, value in logs:
                _write(writer, name, value, step)
        return logs

    # ------------------------------------------------------------------ copies and pickles
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["lock"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.lock = threading.RLock()


class SpalpTaskWrapper(TaskWrapper):
    """The env side of Syllabus for a task-settable env (spalp's task contract).

    Syllabus's sync wrappers reset the env with ``reset(new_task=task, seed=..., options=...)``;
    this wrapper passes the task on as ``options["task"]``, checks that the env echoes it in
    ``info["task"]`` (at reset and at the end of the episode) and exposes it as :attr:`task`,
    which ``GymnasiumSyncWrapper`` reports back with the episode.

    Parameters
    ----------
    env:
        A task-settable env: spalp's own, or any env wrapped in
        :class:`spalp.envs.task_params.TaskParams`.
    task_space:
        The env's :class:`spalp.TaskSpace`; ``None`` reads the ``task_space`` the env declares.

    Attributes
    ----------
    task:
        The task of the current episode (float64, shape ``(d,)``; ``None`` before the first
        reset).
    task_space:
        Syllabus's ``BoxTaskSpace`` of the env's task space (float64), for Syllabus's wrappers.
    spalp_task_space:
        The env's spalp :class:`~spalp.tasks.TaskSpace`.

    Notes
    -----
    A reset without ``new_task`` keeps the env's current task (``TaskWrapper``'s own reset would
    take a ``seed`` or ``options`` for the task). Tasks change at resets only: ``change_task``
    (used by ``GymnasiumSyncWrapper(change_task_on_completion=True)``) raises.
    """

    def __init__(self, env: gym.Env, task_space: TaskSpace | None = None):
        super().__init__(env)
        space = _declared_space(env) if task_space is None else task_space
        if not isinstance(space, TaskSpace):
            raise TypeError(
                f"task_space must be a spalp.TaskSpace, got {type(space).__name__}: {space!r}"
            )
        self.spalp_task_space = space
        self.task_space = BoxTaskSpace(space.to_box())

    def reset(
        self,
        new_task: ArrayLike | None = None,
        *,
        seed: int | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env on ``new_task`` (task units, shape ``(d,)``), or on its current task."""
        options = reset_options(options, "SpalpTaskWrapper.reset")
        if new_task is not None:
            if options.get("task") is not None:
                raise ValueError("pass the task either as new_task or as options['task'], not both")
            options["task"] = self.spalp_task_space.check(new_task, what="new_task")
        obs, info = self.env.reset(seed=seed, options=options or None)
        self.task = check_task_echo(info, options.get("task"), where="reset")
        self.task_completion = 0.0
        info["task_completion"] = 0.0
        return self.observation(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self.task is None:
            raise RuntimeError("SpalpTaskWrapper.step called before reset")
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            check_task_echo(info, self.task, where="terminal step")
        self.task_completion = self._task_completion(obs, reward, terminated, truncated, info)
        info["task_completion"] = self.task_completion
        return self.observation(obs), reward, terminated, truncated, info

    def change_task(self, new_task: Any) -> None:
        raise NotImplementedError(
            f"SpalpTaskWrapper cannot switch to task {new_task!r} mid-episode: spalp envs take "
            "their task at reset; use GymnasiumSyncWrapper(..., change_task_on_completion=False)"
        )


def _write(writer: Any, name: str, value: float, step: int | None) -> None:
    """One scalar to a TensorBoard ``SummaryWriter`` (``add_scalar``) or wandb (``log``)."""
    if hasattr(writer, "add_scalar"):
        writer.add_scalar(name, value, step)
    else:
        writer.log({name: value})


def _check_same_bounds(task_space: Any, space: TaskSpace) -> None:
    if not isinstance(task_space, BoxTaskSpace):
        raise TypeError(
            f"task_space must be a syllabus BoxTaskSpace or None, got {type(task_space).__name__}"
        )
    box_space = TaskSpace.from_box(task_space.gym_space)
    same = np.array_equal(box_space.low, space.low) and np.array_equal(box_space.high, space.high)
    if not same:
        raise ValueError(
            f"task_space's Box [{box_space.low.tolist()}, {box_space.high.tolist()}] differs from "
            f"the teacher's task space [{space.low.tolist()}, {space.high.tolist()}]; build the "
            "teacher on TaskSpace.from_box(task_space.gym_space)"
        )


def _declared_space(env: gym.Env) -> Any:
    try:
        return env.get_wrapper_attr("task_space")
    except AttributeError:
        raise TypeError(
            f"{env} declares no task_space: pass task_space=..., or wrap the env in "
            "spalp.envs.task_params.TaskParams"
        ) from None
