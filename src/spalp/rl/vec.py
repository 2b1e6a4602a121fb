"""One central teacher for Stable-Baselines3 vectorised environments.

:class:`CurriculumVecEnv` is a public ``VecEnvWrapper`` around a ``DummyVecEnv`` or
``SubprocVecEnv`` whose workers are wrapped in :class:`spalp.rl.wrappers.TaskQueueWrapper`. The
teacher stays in the main process; workers only ever receive tasks, through ``set_options`` (first
reset) and ``env_method("queue_task", ...)`` (every later episode).

How an episode is paired with its task
--------------------------------------
SB3's vec envs reset a worker *inside* ``step`` when its episode ends, without options, so the task
of episode ``k + 1`` of worker ``i`` has to be in the worker before episode ``k`` ends. Hence:

1. ``reset()`` draws two tasks per worker: one for the episode starting now (passed as the reset
   option) and one queued for the worker's next episode.
2. When worker ``i``'s episode ends, the terminal step's ``info["task"]`` (reported by the env
   itself, the authority) must equal the task this wrapper recorded for that worker, or
   ``RuntimeError`` is raised. The teacher then gets ``update(task, return, success=...)`` exactly
   once, with the float64 return summed in the worker. Episodes ending in the same step are reported
   in worker order.
3. The worker has already started its queued task; a fresh task is drawn and queued for the
   episode after it.

The lag: each worker's next task is drawn one episode ahead, when its current episode *starts*
rather than when it ends. The draw therefore misses the outcomes of the episodes that end while
that worker runs one episode: its own current one (a lag of exactly one episode with
``n_envs = 1``) and, with ``n_envs`` workers of similar episode lengths, about ``n_envs - 1`` more.
(An unvectorised :class:`~spalp.rl.wrappers.CurriculumWrapper` has no lag.) ALP-GMM and SPALP
refit only every ``fit_rate = 250`` episodes, so the lag changes little for them.

Resuming
--------
:meth:`CurriculumVecEnv.state_dict` returns the tasks in flight (current and queued per worker);
:meth:`CurriculumVecEnv.load_state_dict` makes the next ``reset()`` restart the interrupted episodes
on those tasks and requeue the queued ones *without drawing from the teacher*, so a restored teacher
continues with exactly the draws it would have made in the uninterrupted run.

An exact resume goes further: :meth:`CurriculumVecEnv.worker_states` pickles each worker's whole
env stack (the simulator mid-episode, the episode's step count and return so far, the queued task,
the env's random generator), ``make_curriculum_vec_env(..., worker_states=...)`` rebuilds the
workers from them, and ``load_state_dict(state, running=True)`` takes the tasks in flight as they
are, without a reset: the episodes go on where they were. Only envs whose pickle keeps their state
take part (not those pickled by their constructor arguments, as Gymnasium's ``EzPickle`` envs
such as the Box2D walker are: :meth:`~CurriculumVecEnv.worker_states` returns ``None`` for them).
"""

from __future__ import annotations

import pickle
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecEnvWrapper

from spalp.rl.config import VEC_ENV_KINDS
from spalp.rl.wrappers import (
    _ECHO_ATOL,
    TaskQueueWrapper,
    build_env,
    check_same_space,
    check_teacher,
    tasks_in_flight,
)
from spalp.schema import N_ENVS, check_int, check_value

__all__ = ["CurriculumVecEnv", "make_curriculum_vec_env"]



def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=0, atol=_ECHO_ATOL))


class CurriculumVecEnv(VecEnvWrapper):
    """Share one teacher among the workers of an SB3 ``VecEnv`` (see the module docstring).

    Parameters
    ----------
    venv:
        A ``VecEnv`` whose every worker env is wrapped in :class:`TaskQueueWrapper`
        (:func:`make_curriculum_vec_env` builds one).
    teacher:
        A :class:`spalp.teachers.Teacher`; its ``task_space`` validates every task.

    Attributes
    ----------
    n_reported_:
        Number of episodes reported to the teacher so far.
    last_task_:
        Task of the last episode reported (``None`` before the first).
    """

    def __init__(self, venv: VecEnv, teacher: Any):
        check_teacher(teacher, "CurriculumVecEnv")
        super().__init__(venv)
        wrapped = venv.env_is_wrapped(TaskQueueWrapper)
        if not all(wrapped):
            missing = [i for i, w in enumerate(wrapped) if not w]
            raise ValueError(
                f"CurriculumVecEnv needs every worker env wrapped in TaskQueueWrapper; workers "
                f"{missing} are not (use spalp.rl.vec.make_curriculum_vec_env)"
            )
        self.teacher = teacher
        n = self.num_envs
        self._current: list[np.ndarray | None] = [None] * n
        self._queued: list[np.ndarray | None] = [None] * n
        self._restore: dict[str, list[np.ndarray]] | None = None
        self.n_reported_ = 0
        self.last_task_: np.ndarray | None = None

    # ------------------------------------------------------------------ helpers
    def _draw(self) -> np.ndarray:
        return self.teacher.task_space.check(self.teacher.sample(), what="teacher task")

    def _queue(self, i: int, task: np.ndarray) -> None:
        self.venv.env_method("queue_task", task, indices=[i])
        self._queued[i] = task

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> Any:
        n = self.num_envs
        if self._restore is not None:
            current, queued = self._restore["current"], self._restore["queued"]
            self._restore = None
        else:
            current = [self._draw() for _ in range(n)]
            queued = [self._draw() for _ in range(n)]
        self.venv.set_options([{"task": t} for t in current])
        obs = self.venv.reset()
        self.reset_infos = list(self.venv.reset_infos)
        for i in range(n):
            self._check(self.reset_infos[i], current[i], i, "reset")
            self._current[i] = current[i]
            self._queue(i, queued[i])
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(actions)

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        self.reset_infos = list(self.venv.reset_infos)
        for i in np.flatnonzero(dones):
            i = int(i)
            info = infos[i]
            expected = self._current[i]
            if expected is None:
                raise RuntimeError("CurriculumVecEnv.step_wait called before reset")
            if "task" not in info:
                raise ValueError(
                    f"worker {i}'s env does not report info['task'] at the end of an episode; "
                    "a task-settable env is needed"
                )
            task = np.asarray(info["task"], dtype=np.float64)
            if not _same(task, expected):
                raise RuntimeError(
                    f"worker {i} finished an episode on task {task.tolist()} but the curriculum "
                    f"recorded {expected.tolist()} for it: tasks and episodes are out of step"
                )
            if "episode_return" not in info:
                raise RuntimeError(
                    f"worker {i}'s terminal info lacks 'episode_return' (is TaskQueueWrapper the "
                    "outermost task-aware wrapper?)"
                )
            extra = {"success": bool(info["is_success"])} if "is_success" in info else {}
            self.teacher.update(task, float(info["episode_return"]), **extra)
            self.n_reported_ += 1
            self.last_task_ = task
            # The worker auto-reset on its queued task already; queue the one after it.
            started = self._queued[i]
            assert started is not None
            self._check(self.reset_infos[i], started, i, "auto-reset")
            self._current[i] = started
            self._queue(i, self._draw())
        return obs, rewards, dones, infos

    def _check(self, reset_info: dict[str, Any], expected: np.ndarray, i: int, where: str) -> None:
        # Reset infos are only visible when this wrapper sits right on the SB3 vec env; where they
        # are not, the terminal-step check above still catches any mismatch one episode later.
        if "task" in reset_info:
            got = np.asarray(reset_info["task"], dtype=np.float64)
            if not _same(got, expected):
                raise RuntimeError(
                    f"worker {i} started task {got.tolist()} at {where}, the curriculum sent "
                    f"{expected.tolist()}"
                )

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Tasks in flight: ``{"current": [[...], ...], "queued": [[...], ...]}`` (JSON-able)."""
        if any(t is None for t in self._current + self._queued):
            raise RuntimeError("CurriculumVecEnv has no tasks in flight before its first reset")
        return {
            "current": [t.tolist() for t in self._current],  # type: ignore[union-attr]
            "queued": [t.tolist() for t in self._queued],  # type: ignore[union-attr]
            "n_reported": self.n_reported_,
        }

    def load_state_dict(self, state: dict[str, Any], *, running: bool = False) -> None:
        """Make the next ``reset()`` resume the tasks of :meth:`state_dict` (same ``n_envs``).

        ``running=True``: the workers were rebuilt from :meth:`worker_states` taken with
        ``state``; their episodes go on without a reset, on the tasks ``state`` names.
        """
        current, queued, n_reported = tasks_in_flight(
            state, self.teacher.task_space, self.num_envs, owner="CurriculumVecEnv", kind="vec env"
        )
        if running:
            workers = self.venv.env_method("queue_state")
            for i, worker in enumerate(workers):
                task, next_task = current[i], queued[i]
                if worker["task"] is None or worker["queued_task"] is None or not (
                    _same(np.asarray(worker["task"]), task)
                    and _same(np.asarray(worker["queued_task"]), next_task)
                ):
                    raise ValueError(
                        f"worker {i}'s saved env runs task {worker['task']} with "
                        f"{worker['queued_task']} queued, the curriculum state says "
                        f"{task.tolist()} and {next_task.tolist()}: the checkpoint's files do "
                        "not belong together"
                    )
            self._current, self._queued = list(current), list(queued)
            self._restore = None
        else:
            self._restore = {"current": current, "queued": queued}
        self.n_reported_ = n_reported

    def worker_states(self) -> list[bytes] | None:
        """Each worker's env stack, pickled with its state (``None`` if a worker's cannot be)."""
        states = self.venv.env_method(_EnvState.METHOD)
        return None if any(s is None for s in states) else states


def make_curriculum_vec_env(
    env: str | Callable[[], gym.Env],
    teacher: Any,
    n_envs: int = 1,
    *,
    vec_env: str = "dummy",
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    start_method: str | None = None,
    monitor: bool = True,
    discount: float = 1.0,
    worker_states: list[bytes] | None = None,
) -> CurriculumVecEnv:
    """Build ``n_envs`` task-settable envs in an SB3 vec env sharing ``teacher``.

    Parameters
    ----------
    env:
        A Gymnasium id (made with ``gym.make(env, **env_kwargs)``) or a no-argument factory.
    teacher:
        The central teacher (main process).
    n_envs:
        Number of workers (>= 1).
    vec_env:
        ``"dummy"`` (all workers in this process) or ``"subproc"`` (one process per worker).
    seed:
        If given, worker ``i``'s first reset is seeded with ``seed + i`` (SB3's ``VecEnv.seed``).
    start_method:
        Multiprocessing start method of ``SubprocVecEnv`` (``None``: SB3's default).
    monitor:
        Wrap each worker in SB3's ``Monitor`` (episode returns in SB3's ``rollout/`` logs).
    discount:
        ``gamma`` of the episode returns the teacher gets (1: undiscounted; see
        :class:`~spalp.rl.wrappers.TaskQueueWrapper`).
    worker_states:
        :meth:`CurriculumVecEnv.worker_states` of an earlier vec env (one per worker): the
        workers are rebuilt from them, mid-episode (``env``, ``env_kwargs``, ``monitor``,
        ``discount`` and ``seed`` are then not used); follow with
        ``load_state_dict(state, running=True)``.
    """
    check_teacher(teacher, "make_curriculum_vec_env")
    n_envs = check_value(n_envs, N_ENVS, "n_envs")
    if vec_env not in VEC_ENV_KINDS:
        raise ValueError(f"vec_env must be one of {VEC_ENV_KINDS}, got {vec_env!r}")
    if not (isinstance(env, str) or callable(env)):
        raise TypeError(f"env must be a Gymnasium id or a factory, got {env!r}")
    if seed is not None:
        seed = check_int("make_curriculum_vec_env seed", seed, ge=0)
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise TypeError(f"make_curriculum_vec_env env_kwargs must be a dict, got {env_kwargs!r}")
    if worker_states is not None:
        if len(worker_states) != n_envs:
            raise ValueError(f"{len(worker_states)} worker states for n_envs = {n_envs} workers")
        fns: list[Callable[[], gym.Env]] = [_RestoredEnv(s) for s in worker_states]
        seed = None  # the restored envs carry their own generators
    else:
        fns = [_EnvFactory(env, env_kwargs or {}, teacher.task_space, monitor, discount)
               for _ in range(n_envs)]  # fmt: skip
    if vec_env == "dummy":
        venv: VecEnv = DummyVecEnv(fns)  # type: ignore[arg-type]
    else:
        venv = SubprocVecEnv(fns, start_method=start_method)  # type: ignore[arg-type]
    try:
        for i, declared in enumerate(venv.env_method("declared_task_space")):
            check_same_space(teacher.task_space, declared, f"worker {i}'s env declares")
    except BaseException:
        venv.close()
        raise
    if seed is not None:
        venv.seed(seed)
    return CurriculumVecEnv(venv, teacher)


class _EnvFactory:
    """Picklable env factory for SubprocVecEnv workers."""

    def __init__(
        self,
        env: str | Callable[[], gym.Env],
        kwargs: dict[str, Any],
        space: Any,
        monitor: bool,
        discount: float = 1.0,
    ):
        self.env, self.kwargs, self.space, self.monitor = env, kwargs, space, monitor
        self.discount = discount

    def __call__(self) -> gym.Env:
        wrapped: gym.Env = TaskQueueWrapper(
            build_env(self.env, self.kwargs), task_space=self.space, discount=self.discount
        )
        if self.monitor:
            from stable_baselines3.common.monitor import Monitor

            wrapped = Monitor(wrapped)
        return _EnvState(wrapped)


class _RestoredEnv:
    """Picklable factory of a worker env from its :meth:`CurriculumVecEnv.worker_states` entry."""

    def __init__(self, state: bytes):
        self.state = state

    def __call__(self) -> gym.Env:
        return _EnvState(pickle.loads(self.state))  # the run's own checkpoint


class _EnvState(gym.Wrapper):
    """The outermost wrapper of a worker: :meth:`curriculum_env_state` pickles what it wraps.

    Envs pickled by their constructor arguments (Gymnasium's ``EzPickle``: a fresh env, not the
    running one) and envs that cannot be pickled give ``None``.
    """

    METHOD = "curriculum_env_state"

    def curriculum_env_state(self) -> bytes | None:
        from gymnasium.utils import EzPickle

        if isinstance(self.env.unwrapped, EzPickle):
            return None
        try:
            return pickle.dumps(self.env, protocol=pickle.HIGHEST_PROTOCOL)
        except (pickle.PicklingError, TypeError, AttributeError):
            return None
