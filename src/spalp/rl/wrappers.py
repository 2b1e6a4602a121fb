"""Gymnasium wrappers that feed tasks to a task-settable environment.

A *task-settable* environment accepts ``reset(options={"task": task})`` and reports the task it
runs with in ``info["task"]`` from ``reset`` and every ``step`` (``spalp/StumpTracks-v0`` does).
Two wrappers build on that contract:

- :class:`CurriculumWrapper`: one environment, one teacher in the same process. At each reset it
  asks the teacher for the next task; at each episode end it reports the episode's return (and the
  success flag, when the env reports ``info["is_success"]``) to the teacher.
- :class:`TaskQueueWrapper`: the worker side of :class:`spalp.rl.vec.CurriculumVecEnv` (SB3) and
  :class:`spalp.rl.gym_vector.CurriculumVectorEnv` (Gymnasium's vector envs). It holds the task
  queued for the *next* reset, so that an automatic reset (which passes no options) starts the next
  episode on the task the central teacher chose.

Both check the echo ``info["task"]`` so that a task silently not reaching the simulator is an
error, not a quiet no-op.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from spalp.envs.task_params import reset_options
from spalp.schema import Field, check_int, check_value
from spalp.tasks import TaskSpace
from spalp.teachers._checks import get_int

__all__ = [
    "CurriculumWrapper",
    "TaskQueueWrapper",
    "check_same_space",
    "check_task_echo",
    "check_teacher",
    "space_mismatch",
]

# The keys of a vectorised curriculum's state_dict.
_STATE_KEYS = ("current", "queued", "n_reported")

# Echoed tasks may differ from the requested one by the round-off of TaskSpace.check's clipping.
_ECHO_ATOL = 1e-8


def check_task_echo(info: dict[str, Any], expected: np.ndarray | None, *, where: str) -> np.ndarray:
    """Return ``info["task"]`` (float64), checking it is present and (if given) is ``expected``.

    Raises ``ValueError`` when the environment does not report its task (it is then not a
    task-settable environment) or reports another task than the one requested.
    """
    if "task" not in info:
        raise ValueError(
            f"the environment does not report its task in info['task'] ({where}); curriculum "
            "wrappers need an env that accepts reset(options={'task': ...}) and echoes the task "
            "in the info of reset and step (as spalp/StumpTracks-v0 does)"
        )
    echoed = np.asarray(info["task"], dtype=np.float64)
    if expected is not None and (
        echoed.shape != expected.shape or not np.allclose(echoed, expected, rtol=0, atol=_ECHO_ATOL)
    ):
        raise ValueError(
            f"the environment runs task {echoed.tolist()} but was given {expected.tolist()} "
            f"({where}): the task did not reach the simulator"
        )
    return echoed


def check_teacher(teacher: Any, where: str) -> TaskSpace:
    """``teacher.task_space``, checking ``teacher`` is a spalp teacher; ``where`` names the caller.

    A teacher here is a :class:`spalp.teachers.Teacher` or anything with ``sample()``,
    ``update(task, reward)`` and a :class:`spalp.TaskSpace` ``task_space``; anything else is a
    ``TypeError`` saying so.
    """
    space = getattr(teacher, "task_space", None)
    if not (
        isinstance(space, TaskSpace)
        and callable(getattr(teacher, "sample", None))
        and callable(getattr(teacher, "update", None))
    ):
        shown = repr(teacher)
        shown = shown if len(shown) <= 200 else shown[:200] + "..."
        raise TypeError(
            f"{where}: teacher must be a spalp teacher (a spalp.teachers.Teacher, or anything with "
            f"sample(), update(task, reward) and a spalp.TaskSpace task_space), got "
            f"{type(teacher).__name__}: {shown}"
        )
    return space


def check_same_space(teacher_space: TaskSpace, other: TaskSpace | None, what: str) -> None:
    """``ValueError`` unless ``other`` (the task space ``what`` declares, ``None``: none) has the
    teacher's bounds: an env would otherwise be handed tasks it was not built for."""
    problem = None if other is None else space_mismatch(teacher_space, other)
    if problem is not None:
        raise ValueError(
            f"the teacher's task space {teacher_space!r} differs from the task space {what}, "
            f"{other!r}: {problem}; build the teacher on the env's task space "
            "(env.get_wrapper_attr('task_space'))"
        )


def space_mismatch(teacher_space: TaskSpace, env_space: TaskSpace) -> str | None:
    """How the bounds of two task spaces differ, in words (``None`` if they are equal)."""
    if teacher_space.dim != env_space.dim:
        return (
            f"the teacher's task space has {teacher_space.dim} dimensions "
            f"{list(teacher_space.names)}, the env's {env_space.dim} {list(env_space.names)}"
        )
    differ = []
    for i in range(teacher_space.dim):
        ours = (float(teacher_space.low[i]), float(teacher_space.high[i]))
        theirs = (float(env_space.low[i]), float(env_space.high[i]))
        if ours != theirs:
            differ.append(
                f"dimension {i} ({teacher_space.names[i]}): teacher [{ours[0]!r}, {ours[1]!r}], "
                f"env [{theirs[0]!r}, {theirs[1]!r}]"
            )
    return "; ".join(differ) or None


class CurriculumWrapper(gym.Wrapper):
    """Draw each episode's task from ``teacher`` and report the episode's outcome back to it.

    Parameters
    ----------
    env:
        A task-settable environment (see the module docstring).
    teacher:
        A :class:`spalp.teachers.Teacher` (anything with ``sample()``, ``update(task, reward,
        **info)`` and ``task_space``). It lives in this process: use
        :class:`spalp.rl.vec.CurriculumVecEnv` for SB3 vectorised environments.

    Notes
    -----
    At each episode end (``terminated or truncated``) the teacher gets
    ``teacher.update(task, episode_return, success=info["is_success"])``, the ``success`` keyword
    only when the env reports ``is_success``. ``episode_return`` is the undiscounted sum of the
    env's rewards (float64). Normalising it to [0, 1] is the teacher's job (its ``reward_range``
    option), not this wrapper's.
    """

    def __init__(self, env: gym.Env, teacher: Any):
        super().__init__(env)
        check_teacher(teacher, "CurriculumWrapper")
        self.teacher = teacher
        self.task_: np.ndarray | None = None
        self.episode_return_ = 0.0
        self._reported = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset on the teacher's next task; ``options`` must not contain ``"task"``."""
        options = reset_options(options, "CurriculumWrapper.reset")
        if "task" in options:
            raise ValueError(
                "CurriculumWrapper chooses the tasks itself; do not pass options['task'] (reset "
                "the unwrapped env to run a task of your own)"
            )
        task = self.teacher.task_space.check(self.teacher.sample(), what="teacher task")
        options["task"] = task
        obs, info = self.env.reset(seed=seed, options=options)
        check_task_echo(info, task, where="reset")
        self.task_ = task
        self.episode_return_ = 0.0
        self._reported = False
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self.task_ is None:
            raise RuntimeError("CurriculumWrapper.step called before reset")
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.episode_return_ += float(reward)
        if (terminated or truncated) and not self._reported:
            task = check_task_echo(info, self.task_, where="terminal step")
            extra = {"success": bool(info["is_success"])} if "is_success" in info else {}
            self.teacher.update(task, self.episode_return_, **extra)
            self._reported = True  # stepping past the end must not report the episode twice
        return obs, reward, terminated, truncated, info


class TaskQueueWrapper(gym.Wrapper):
    """Hold the task of the next episode, for resets that pass no options (SB3's auto-reset).

    :meth:`queue_task` stores a task; the next ``reset`` without ``options["task"]`` consumes it.
    A ``reset`` with ``options["task"]`` uses that task and keeps the queue. A reset with neither
    raises ``RuntimeError`` (the central teacher's bookkeeping would be wrong otherwise).

    On the terminal step of an episode, ``info["episode_return"]`` carries the episode's return
    (float64 sum of rewards, unaffected by the float32 reward buffers of SB3's vec envs;
    ``sum_t discount**t * r_t`` with a ``discount`` below 1).

    Vector envs that send the same call to every worker (Gymnasium's ``AsyncVectorEnv.call``)
    deliver per-worker tasks through :meth:`queue_tasks`: a ``{worker_index: task}`` mapping of
    which each worker takes only its own entry.

    Parameters
    ----------
    env:
        A task-settable environment.
    task_space:
        If given, queued tasks are validated against it (clear ``ValueError`` on shape / bounds).
    worker_index:
        This worker's index in its vector env (``0 <= worker_index < n_envs``), needed by
        :meth:`queue_tasks`; ``None`` (the default) for a worker that is only fed by
        :meth:`queue_task`.
    discount:
        ``gamma`` of the reported return, in (0, 1] (default 1: the undiscounted sum).
    """

    def __init__(
        self,
        env: gym.Env,
        task_space: TaskSpace | None = None,
        worker_index: int | None = None,
        discount: float = 1.0,
    ):
        super().__init__(env)
        discount = check_value(discount, Field(float, gt=0, le=1), "TaskQueueWrapper discount")
        self.discount = float(discount)
        self._weight = 1.0  # discount**t of the episode's next reward
        if worker_index is not None:
            worker_index = check_int("TaskQueueWrapper worker_index", worker_index, ge=0)
        if not (task_space is None or isinstance(task_space, TaskSpace)):
            raise TypeError(
                f"TaskQueueWrapper task_space must be a spalp.TaskSpace or None, got "
                f"{type(task_space).__name__}: {task_space!r}"
            )
        self.task_space = task_space
        self.worker_index = None if worker_index is None else int(worker_index)
        self.queued_task_: np.ndarray | None = None
        self.task_: np.ndarray | None = None
        self.episode_return_ = 0.0

    def queue_task(self, task: ArrayLike) -> None:
        """Use ``task`` (task units, shape ``(d,)``) at the next reset that passes no task."""
        if self.task_space is not None:
            arr = self.task_space.check(task, what="queued task")
        else:
            arr = np.array(task, dtype=np.float64)
        self.queued_task_ = arr

    def queue_tasks(self, tasks: Mapping[int, ArrayLike], *, replace: bool = False) -> bool:
        """Queue ``tasks[worker_index]`` (task units, shape ``(d,)``) if ``tasks`` has this worker.

        Returns whether this worker took a task. Unless ``replace``, a task still queued (not yet
        started by a reset) is never overwritten: ``RuntimeError`` instead, since the central
        teacher would lose track of it.
        """
        if self.worker_index is None:
            raise RuntimeError(
                "TaskQueueWrapper.queue_tasks needs the worker's index: build the wrapper with "
                "worker_index=i (spalp.rl.gym_vector.make_curriculum_vector_env does)"
            )
        if self.worker_index not in tasks:
            return False
        task = tasks[self.worker_index]
        if self.queued_task_ is not None and not replace:
            raise RuntimeError(
                f"worker {self.worker_index} still holds the queued task "
                f"{self.queued_task_.tolist()}, not yet started; refusing to replace it with "
                f"{np.asarray(task).tolist()}"
            )
        self.queue_task(task)
        return True

    def queue_state(self) -> dict[str, Any]:
        """This worker's index, running task and queued task (lists, or ``None``), for checks."""
        return {
            "worker_index": self.worker_index,
            "task": None if self.task_ is None else self.task_.tolist(),
            "queued_task": None if self.queued_task_ is None else self.queued_task_.tolist(),
        }

    def declared_task_space(self) -> TaskSpace | None:
        """The :class:`spalp.TaskSpace` the wrapped env declares (``None`` if it declares none)."""
        try:
            space = self.env.get_wrapper_attr("task_space")
        except AttributeError:
            return None
        return space if isinstance(space, TaskSpace) else None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        options = reset_options(options, "TaskQueueWrapper.reset")
        if options.get("task") is not None and self.task_space is not None:
            task = self.task_space.check(options["task"], what="TaskQueueWrapper options['task']")
        elif options.get("task") is not None:
            task = np.asarray(options["task"], dtype=np.float64)
        elif self.queued_task_ is not None:
            task, self.queued_task_ = self.queued_task_, None
        else:
            raise RuntimeError(
                "TaskQueueWrapper.reset: no task given in options and none queued; the central "
                "teacher must queue the next task before an episode ends"
            )
        options["task"] = task
        obs, info = self.env.reset(seed=seed, options=options)
        self.task_ = check_task_echo(info, task, where="reset")
        self.episode_return_, self._weight = 0.0, 1.0
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.episode_return_ += self._weight * float(reward)
        self._weight *= self.discount
        if terminated or truncated:
            check_task_echo(info, self.task_, where="terminal step")
            info["episode_return"] = self.episode_return_
        return obs, reward, terminated, truncated, info


def build_env(env: str | Callable[[], gym.Env], kwargs: dict[str, Any]) -> gym.Env:
    """The env of a worker: ``gym.make(env, **kwargs)`` for a Gymnasium id, else ``env()``.

    Imports :mod:`spalp.envs` first, so that spalp's own ids exist in fresh worker processes.
    """
    if isinstance(env, str):
        import spalp.envs  # noqa: F401 - registers spalp's ids inside fresh worker processes

        return gym.make(env, **kwargs)
    return env()


def tasks_in_flight(
    state: dict[str, Any],
    space: TaskSpace,
    n_envs: int,
    *,
    owner: str,
    kind: str,
    queued_may_be_empty: bool = False,
) -> tuple[list[np.ndarray], list[np.ndarray | None], int]:
    """``(current, queued, n_reported)`` of a vectorised curriculum's ``state_dict``, validated.

    ``owner`` (the class) and ``kind`` (``"vec env"``, ``"vector env"``) word the errors;
    ``queued_may_be_empty`` admits ``None`` queued tasks (Gymnasium's NEXT_STEP autoreset).
    """
    label = f"{owner} state"
    if not isinstance(state, Mapping):
        raise ValueError(
            f"{label} must be a dict with keys {list(_STATE_KEYS)} (from {owner}.state_dict()), "
            f"got {type(state).__name__}: {state!r}"
        )
    missing = [k for k in _STATE_KEYS if k not in state]
    unknown = sorted(str(k) for k in state if k not in _STATE_KEYS)
    if missing or unknown:
        raise ValueError(
            f"not a {label}: it must have exactly the keys {list(_STATE_KEYS)}; missing "
            f"{missing}, unknown {unknown}"
        )
    lists = {}
    for name in ("current", "queued"):
        tasks = state[name]
        if not isinstance(tasks, list | tuple):
            raise ValueError(
                f"{label} {name!r} must be a list of tasks (one per worker), got {tasks!r}"
            )
        if len(tasks) != n_envs:
            raise ValueError(
                f"curriculum state holds tasks for {len(tasks)} workers ({label} {name!r}), this "
                f"{kind} has {n_envs}; resume with the same n_envs"
            )
        lists[name] = tasks

    def check(task: Any, name: str, i: int) -> np.ndarray:
        return space.check(task, what=f"{label} {name!r} task of worker {i}")

    current = [check(t, "current", i) for i, t in enumerate(lists["current"])]
    queued = [
        None if t is None and queued_may_be_empty else check(t, "queued", i)
        for i, t in enumerate(lists["queued"])
    ]
    n_reported = get_int(state, "n_reported", minimum=0, where=label)
    return current, queued, n_reported
