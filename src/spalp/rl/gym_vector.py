"""One central teacher for Gymnasium's own vector envs (``SyncVectorEnv`` / ``AsyncVectorEnv``).

:class:`CurriculumVectorEnv` is a ``gymnasium.vector.VectorWrapper`` around a vector env whose
sub-envs are wrapped in :class:`spalp.rl.wrappers.TaskQueueWrapper` (one ``worker_index`` each);
:func:`make_curriculum_vector_env` builds one. The teacher stays in the main process; workers only
ever receive tasks. This is the glue for CleanRL-style loops; :mod:`spalp.rl.vec` is the SB3 one.

Per-worker delivery
-------------------
``AsyncVectorEnv.call(name, *args)`` sends the same arguments to every worker, so tasks travel as
one ``call("queue_tasks", {worker_index: task, ...})`` per step: each worker queues its own entry
(if any) and the main process checks that exactly the addressed workers took one. A worker refuses
to overwrite a task it has not started yet. The next reset of a worker (its auto-reset, or a
``reset()`` of this wrapper, which passes no task in the options) starts its queued task.

How an episode is paired with its task
--------------------------------------
When worker ``i``'s episode ends, the terminal step's ``info["task"]`` (reported by the env itself,
the authority) must equal the task this wrapper recorded for that worker, or ``RuntimeError`` is
raised. The teacher then gets ``update(task, return, success=...)`` exactly once, with the float64
return summed in the worker (``success`` only when the env reports ``info["is_success"]``).
Episodes ending in the same step are reported in worker order. Every reset's ``info["task"]`` is
checked against the task sent, so a task that goes astray is caught when its episode starts.

The autoreset modes (``env.metadata["autoreset_mode"]``):

- ``NEXT_STEP`` (Gymnasium's default): a finished worker resets during the *next* ``step()`` (which
  ignores that worker's action). The next task is drawn at the terminal step, *after* the teacher
  got the finished episode, and queued; the worker starts it one step later. No draw ahead.
- ``SAME_STEP``: the worker resets inside the terminal step, so its next task must already be
  queued: as in :class:`spalp.rl.vec.CurriculumVecEnv`, each worker's next task is drawn one
  episode ahead (when its current episode starts). The terminal step's info is read from
  ``info["final_info"]``; the top-level ``info["task"]`` is the new episode's.
- ``DISABLED``: as ``NEXT_STEP``, but the caller resets finished workers with
  ``reset(options={"reset_mask": mask})``; stepping a finished worker first is a ``RuntimeError``.

A ``reset()`` abandons the running episodes of the workers it resets (they are not reported) and
starts their queued tasks, drawing one only for a worker with none queued.

Resuming
--------
:meth:`CurriculumVectorEnv.state_dict` returns the tasks in flight (per worker: the episode running,
or about to start, and the queued one, ``None`` where none is queued); after
:meth:`CurriculumVectorEnv.load_state_dict` the next ``reset()`` restarts those tasks *without
drawing from the teacher*, so a restored teacher continues with the draws of the uninterrupted run.
The format is that of :meth:`spalp.rl.vec.CurriculumVecEnv.state_dict` (plus ``None`` entries).
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv, VectorEnv, VectorWrapper

from spalp.envs.task_params import reset_options
from spalp.rl.wrappers import (
    _ECHO_ATOL,
    TaskQueueWrapper,
    build_env,
    check_same_space,
    check_teacher,
    tasks_in_flight,
)
from spalp.schema import check_int

try:  # Gymnasium >= 1.1
    from gymnasium.vector import AutoresetMode
except ImportError as exc:  # pragma: no cover - depends on the installed Gymnasium
    raise ImportError("spalp.rl.gym_vector needs gymnasium>=1.1 (AutoresetMode)") from exc

__all__ = ["CurriculumVectorEnv", "make_curriculum_vector_env"]

VECTORIZATIONS = ("sync", "async")


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=0, atol=_ECHO_ATOL))


def _as_autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    """``mode`` as an ``AutoresetMode``: the enum, its value (``"NextStep"``) or its name."""
    if isinstance(mode, AutoresetMode):
        return mode
    if isinstance(mode, str):
        for member in AutoresetMode:
            if mode in (member.value, member.name, member.name.lower()):
                return member
    choices = [m.name.lower() for m in AutoresetMode]
    raise ValueError(f"autoreset_mode must be an AutoresetMode or one of {choices}, got {mode!r}")


def _info_at(infos: Mapping[str, Any], key: str, i: int) -> Any:
    """Worker ``i``'s entry of the batched ``infos[key]`` (``None`` where its ``_key`` is off)."""
    mask = infos.get(f"_{key}")
    if key not in infos or mask is None or not bool(mask[i]):
        return None
    return infos[key][i]


class CurriculumVectorEnv(VectorWrapper):
    """Share one teacher among the sub-envs of a Gymnasium vector env (see the module docstring).

    Parameters
    ----------
    env:
        A ``SyncVectorEnv`` or ``AsyncVectorEnv`` (or a vector wrapper of one that keeps the infos)
        whose every sub-env is wrapped in :class:`TaskQueueWrapper`; worker indices left ``None``
        are set to ``0 .. n_envs - 1`` here.
    teacher:
        A :class:`spalp.teachers.Teacher`; its ``task_space`` validates every task and must have
        the bounds of the task space each sub-env declares (``ValueError`` naming the bounds
        that differ, at construction).
    seed:
        Seed of the first ``reset()`` called without one (sub-env ``i`` gets ``seed + i``): a
        non-negative integer or ``None``.

    Attributes
    ----------
    autoreset_mode:
        The vector env's ``AutoresetMode``.
    n_reported_:
        Number of episodes reported to the teacher so far.
    last_task_:
        Task of the last episode reported (``None`` before the first).
    """

    def __init__(self, env: VectorEnv, teacher: Any, *, seed: int | None = None):
        space = check_teacher(teacher, "CurriculumVectorEnv")
        if seed is not None:
            seed = check_int("CurriculumVectorEnv seed", seed, ge=0)
        super().__init__(env)
        self.autoreset_mode = _autoreset_mode_of(env)
        _check_workers(env.unwrapped, space)
        self.teacher = teacher
        n = self.num_envs
        self._current: list[np.ndarray | None] = [None] * n  # the episode running
        self._pending: list[np.ndarray | None] = [None] * n  # queued in the worker, not started
        self._finished = np.zeros(n, dtype=np.bool_)  # reported, reset not yet done
        self._restore: dict[str, list[Any]] | None = None
        self._seed = None if seed is None else int(seed)
        self.n_reported_ = 0
        self.last_task_: np.ndarray | None = None

    # ------------------------------------------------------------------ delivery
    def _draw(self) -> np.ndarray:
        return self.teacher.task_space.check(self.teacher.sample(), what="teacher task")

    def _send(self, tasks: dict[int, np.ndarray], *, replace: bool = False) -> None:
        """Queue ``tasks`` (``{worker: task}``) in their workers, checking each took its own."""
        if not tasks:
            return
        tasks = {int(i): task for i, task in tasks.items()}
        took = self.env.unwrapped.call("queue_tasks", tasks, replace=replace)
        wrong = [i for i in range(self.num_envs) if bool(took[i]) != (i in tasks)]
        if wrong:
            raise RuntimeError(
                f"tasks sent to workers {sorted(tasks)} were taken by workers "
                f"{[i for i, t in enumerate(took) if t]}: worker indices are out of order"
            )
        for i, task in tasks.items():
            self._pending[i] = task

    def _start(self, infos: Mapping[str, Any], i: int, where: str) -> None:
        """Worker ``i`` has just reset: check it started its queued task and record it."""
        expected = self._pending[i]
        if expected is None:
            raise RuntimeError(f"worker {i} reset ({where}) with no task queued by the curriculum")
        got = _info_at(infos, "task", i)
        if got is None:
            raise ValueError(f"worker {i}'s env does not report info['task'] at {where}")
        got = np.asarray(got, dtype=np.float64)
        if not _same(got, expected):
            raise RuntimeError(
                f"worker {i} started task {got.tolist()} at {where}, the curriculum sent "
                f"{expected.tolist()}"
            )
        self._current[i], self._pending[i] = expected, None
        self._finished[i] = False

    def _report(self, final: Mapping[str, Any], i: int) -> None:
        """Worker ``i``'s episode ended: check its task and report it to the teacher once."""
        expected = self._current[i]
        assert expected is not None
        task = _info_at(final, "task", i)
        if task is None:
            raise ValueError(
                f"worker {i}'s env does not report info['task'] at the end of an episode; a "
                "task-settable env is needed"
            )
        task = np.array(task, dtype=np.float64)
        if not _same(task, expected):
            raise RuntimeError(
                f"worker {i} finished an episode on task {task.tolist()} but the curriculum "
                f"recorded {expected.tolist()} for it: tasks and episodes are out of step"
            )
        ret = _info_at(final, "episode_return", i)
        if ret is None:
            raise RuntimeError(
                f"worker {i}'s terminal info lacks 'episode_return' (is TaskQueueWrapper the "
                "outermost task-aware wrapper of each sub-env?)"
            )
        success = _info_at(final, "is_success", i)
        extra = {} if success is None else {"success": bool(success)}
        self.teacher.update(task, float(ret), **extra)
        self.n_reported_ += 1
        self.last_task_ = task

    # ------------------------------------------------------------------ VectorEnv API
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset all workers (or ``options["reset_mask"]``'s) on their queued / restored tasks.

        ``options`` go to every sub-env's reset and must not contain ``"task"``.
        """
        options = reset_options(options, "CurriculumVectorEnv.reset")
        if "task" in options:
            raise ValueError(
                "CurriculumVectorEnv chooses the tasks itself; do not pass options['task']"
            )
        mask = self._reset_mask(options.get("reset_mask"))
        if self._seed is not None:  # the first reset only
            seed = self._seed if seed is None else seed
            self._seed = None
        restore, self._restore = self._restore, None
        if restore is not None:
            if not mask.all():
                raise ValueError("the first reset after load_state_dict must reset every worker")
            self._send(dict(enumerate(restore["current"])), replace=True)
        else:
            self._send({i: self._draw() for i in np.flatnonzero(mask) if self._pending[i] is None})
        obs, infos = self.env.reset(seed=seed, options=options)
        for i in np.flatnonzero(mask):
            self._start(infos, int(i), "reset")
        queued = restore["queued"] if restore is not None else [None] * self.num_envs
        self._send({i: t for i, t in enumerate(queued) if t is not None})
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            self._send({i: self._draw() for i in np.flatnonzero(mask) if self._pending[i] is None})
        return obs, infos

    def _reset_mask(self, mask: Any) -> np.ndarray:
        if mask is None:
            return np.ones(self.num_envs, dtype=np.bool_)
        n = self.num_envs
        if not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (n,)):
            raise ValueError(
                f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), got "
                f"{mask!r}"
            )
        return mask.copy()

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every worker, report the episodes that end and queue their workers' next tasks.

        ``actions``: the batched actions, shape ``(n_envs, *single_action_space.shape)``.
        """
        if any(t is None for t in self._current):
            raise RuntimeError("CurriculumVectorEnv.step called before reset")
        if self.autoreset_mode == AutoresetMode.DISABLED and self._finished.any():
            raise RuntimeError(
                f"workers {np.flatnonzero(self._finished).tolist()} finished their episodes; with "
                "AutoresetMode.DISABLED reset them first (reset(options={'reset_mask': mask}))"
            )
        resetting = self._finished.copy()  # NEXT_STEP: these reset in this step
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        for i in np.flatnonzero(resetting):
            self._start(infos, int(i), "auto-reset")
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        final = infos.get("final_info", {}) if same_step else infos
        draws: dict[int, np.ndarray] = {}
        for i in map(int, np.flatnonzero(np.logical_or(terminations, truncations))):
            if same_step and not bool(infos.get("_final_info", np.zeros(i + 1, bool))[i]):
                raise RuntimeError(f"worker {i} ended an episode without info['final_info']")
            self._report(final, i)
            if same_step:
                self._start(infos, i, "auto-reset")
            else:
                self._finished[i] = True
            if self._pending[i] is None:
                draws[i] = self._draw()
        self._send(draws)
        return obs, rewards, terminations, truncations, infos

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Tasks in flight: ``{"current": [[...], ...], "queued": [[...] | None, ...]}``.

        JSON-able, with ``"n_reported"``. A worker that finished its episode but has not reset yet
        (``NEXT_STEP``, ``DISABLED``) is saved as about to start its queued task.
        """
        if any(t is None for t in self._current):
            raise RuntimeError("CurriculumVectorEnv has no tasks in flight before its first reset")
        current, queued = [], []
        for i in range(self.num_envs):
            now, nxt = self._current[i], self._pending[i]
            if self._finished[i]:
                now, nxt = nxt, None
            assert now is not None
            current.append(now.tolist())
            queued.append(None if nxt is None else nxt.tolist())
        return {"current": current, "queued": queued, "n_reported": self.n_reported_}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Make the next ``reset()`` resume the tasks of :meth:`state_dict` (same ``n_envs``)."""
        current, queued, self.n_reported_ = tasks_in_flight(
            state, self.teacher.task_space, self.num_envs, owner="CurriculumVectorEnv",
            kind="vector env", queued_may_be_empty=True,
        )  # fmt: skip
        self._restore = {"current": current, "queued": queued}


def _autoreset_mode_of(env: VectorEnv) -> AutoresetMode:
    mode = env.metadata.get("autoreset_mode")
    if mode is None:
        raise ValueError(
            f"{env} has no 'autoreset_mode' in its metadata; CurriculumVectorEnv needs a "
            "Gymnasium >= 1.1 SyncVectorEnv or AsyncVectorEnv"
        )
    return _as_autoreset_mode(mode)


def _check_workers(base: Any, space: Any) -> None:
    """Check every sub-env has a TaskQueueWrapper with worker index ``i``; set unset indices.

    Also check that the task space every sub-env declares (and its TaskQueueWrapper's, if it has
    one) has the bounds of ``space``, the teacher's.
    """
    if not (hasattr(base, "call") and hasattr(base, "set_attr")):
        raise TypeError(f"CurriculumVectorEnv needs a vector env with call/set_attr, got {base!r}")
    n = base.num_envs
    missing = [i for i, ok in enumerate(base.call("has_wrapper_attr", "queue_tasks")) if not ok]
    if missing:
        raise ValueError(
            f"CurriculumVectorEnv needs every sub-env wrapped in TaskQueueWrapper; sub-envs "
            f"{missing} are not (use spalp.rl.gym_vector.make_curriculum_vector_env)"
        )
    indices = [s["worker_index"] for s in base.call("queue_state")]
    if all(i is None for i in indices):
        base.set_attr("worker_index", list(range(n)))
        indices = [s["worker_index"] for s in base.call("queue_state")]
    if indices != list(range(n)):
        raise ValueError(
            f"the sub-envs' TaskQueueWrapper worker indices are {indices}, expected "
            f"{list(range(n))} (sub-env i needs worker_index=i)"
        )
    declared = base.call("declared_task_space")
    queues = base.get_attr("task_space")
    for i, (env_space, queue_space) in enumerate(zip(declared, queues, strict=True)):
        for what, other in ((" declares", env_space), ("'s TaskQueueWrapper checks", queue_space)):
            check_same_space(space, other, f"sub-env {i}{what}")


def make_curriculum_vector_env(
    env: str | Callable[[], gym.Env],
    teacher: Any,
    n_envs: int = 1,
    *,
    vectorization: str = "sync",
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    start_method: str | None = None,
) -> CurriculumVectorEnv:
    """Build ``n_envs`` task-settable envs in a Gymnasium vector env sharing ``teacher``.

    Parameters
    ----------
    env:
        A Gymnasium id (made with ``gym.make(env, **env_kwargs)``) or a no-argument factory.
    teacher:
        The central teacher (main process); its task space must have the env's bounds.
    n_envs:
        Number of sub-envs, an integer >= 1 (not a float, not a bool).
    vectorization:
        ``"sync"`` (``SyncVectorEnv``, all in this process) or ``"async"`` (``AsyncVectorEnv``, one
        process per sub-env).
    seed:
        If given, the first ``reset()`` without a seed seeds sub-env ``i`` with ``seed + i``.
    autoreset_mode:
        ``AutoresetMode`` (or its name: ``"next_step"``, ``"same_step"``, ``"disabled"``).
    start_method:
        Multiprocessing start method of ``AsyncVectorEnv`` (``None``: Gymnasium's default).
    """
    space = check_teacher(teacher, "make_curriculum_vector_env")
    n_envs = check_int("make_curriculum_vector_env n_envs", n_envs)
    if vectorization not in VECTORIZATIONS:
        raise ValueError(f"vectorization must be one of {VECTORIZATIONS}, got {vectorization!r}")
    if not (isinstance(env, str) or callable(env)):
        raise TypeError(f"env must be a Gymnasium id or a factory, got {env!r}")
    methods = multiprocessing.get_all_start_methods()
    if start_method is not None and start_method not in methods:
        raise ValueError(
            f"make_curriculum_vector_env start_method must be None or one of {methods}, got "
            f"{start_method!r}"
        )
    if not (env_kwargs is None or isinstance(env_kwargs, Mapping)):
        raise TypeError(
            f"make_curriculum_vector_env env_kwargs must be a dict of gym.make keyword arguments "
            f"or None, got {type(env_kwargs).__name__}: {env_kwargs!r}"
        )
    if seed is not None:
        seed = check_int("make_curriculum_vector_env seed", seed, ge=0)
    mode = _as_autoreset_mode(autoreset_mode)
    kwargs = dict(env_kwargs or {})
    fns = [_WorkerFactory(env, kwargs, space, i) for i in range(n_envs)]
    if vectorization == "sync":
        venv: VectorEnv = SyncVectorEnv(fns, autoreset_mode=mode)
    else:
        venv = AsyncVectorEnv(fns, context=start_method, autoreset_mode=mode)
    try:
        return CurriculumVectorEnv(venv, teacher, seed=seed)
    except BaseException:
        venv.close()  # its worker processes, when refused (task spaces that differ, say)
        raise


class _WorkerFactory:
    """Picklable factory of sub-env ``index``, in a TaskQueueWrapper that knows its index."""

    def __init__(
        self, env: str | Callable[[], gym.Env], kwargs: dict[str, Any], space: Any, index: int
    ):
        self.env, self.kwargs, self.space, self.index = env, kwargs, space, index

    def __call__(self) -> gym.Env:
        made = build_env(self.env, self.kwargs)
        return TaskQueueWrapper(made, task_space=self.space, worker_index=self.index)
