"""Make an ordinary Gymnasium environment task-settable, in one line.

:class:`TaskParams` maps the named dimensions of a :class:`~spalp.tasks.TaskSpace` onto parameters
of an existing environment, either attributes (dotted paths on ``env.unwrapped``) or setter
functions, so that the env follows spalp's task contract: it takes its task through
``reset(options={"task": task})``, reports it in ``info["task"]`` from ``reset`` and ``step``, and
declares a ``task_space``. The curriculum glue (:mod:`spalp.rl.wrappers`, :mod:`spalp.rl.vec`)
then drives it like spalp's own environments.

Example
-------
>>> import gymnasium as gym
>>> from spalp import TaskSpace
>>> from spalp.envs.task_params import TaskParams
>>> space = TaskSpace([0.5, 0.5], [2.0, 2.0], names=("m", "l"))  # Pendulum mass (kg), length (m)
>>> env = TaskParams(gym.make("Pendulum-v1"), space)
>>> obs, info = env.reset(seed=0, options={"task": [1.5, 0.8]})
>>> env.unwrapped.m, env.unwrapped.l
(1.5, 0.8)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from spalp.tasks import TaskSpace

__all__ = ["Setter", "TaskParams", "reset_options"]

#: How one task dimension reaches the env: a dotted attribute path on ``env.unwrapped`` (for
#: example ``"m"`` or ``"model.opt.gravity"``), or a function ``f(env.unwrapped, value)``.
Setter = str | Callable[[Any, float], None]

_APPLY_AT = ("before_reset", "after_reset")


def reset_options(options: Any, where: str) -> dict[str, Any]:
    """A new dict of a ``reset``'s ``options`` (``None``: empty); ``where`` names the reset.

    Raises ``TypeError`` when ``options`` is neither a mapping nor ``None`` (a list, say).
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(
            f"{where}: options must be a dict (for example {{'task': [...]}}) or None, got "
            f"{type(options).__name__}: {options!r}"
        )
    return dict(options)


class TaskParams(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Set parameters of ``env`` from a task at every reset, and report the task in the infos.

    Parameters
    ----------
    env:
        Any Gymnasium environment (made with ``gym.make`` or not).
    task_space:
        The tasks, shape ``(d,)``, in the units of the env's parameters; its ``names`` name the
        dimensions that ``setters`` maps.
    setters:
        For each name of ``task_space``, a :data:`Setter`: a dotted attribute path on
        ``env.unwrapped`` (its attribute must already exist, which catches typos) or a function
        ``f(env.unwrapped, value)`` called with the value as a Python float. ``None`` maps every
        name to the attribute of that name, so ``TaskSpace(..., names=("m", "l"))`` sets
        Pendulum's ``m`` and ``l``. Every dimension must be mapped, and only those, each to a
        parameter of its own: names must be distinct, and two dimensions setting one attribute
        (or given one function) are refused.
    default_task:
        The task until one is given, shape ``(d,)``; ``None`` means the centre of the task space
        ``(low + high) / 2``.
    apply_at:
        ``"before_reset"`` (default): the task is applied before the wrapped env's reset, which
        then sees it (terrain or initial-state generation, for example). ``"after_reset"``: for
        envs whose reset rebuilds the objects holding the parameters (Box2D worlds, say); the
        first observation of the episode then predates the task.

    Notes
    -----
    ``reset(options={"task": task})`` validates ``task`` with ``task_space.check`` (``ValueError``
    naming the value if it is malformed or outside the bounds), applies it to the env (see
    ``apply_at``), and keeps it for later resets; a reset without ``options["task"]`` re-applies the
    last task (the default task before the first). Other option keys go to the wrapped env. The
    task is applied at resets only, never mid-episode. ``options`` must be a dict or ``None``.
    ``info["task"]`` (float64 array of shape ``(d,)``) reports the task in force from ``reset``
    and every ``step``.
    Setters must set absolute values: they run at every reset.

    Attributes
    ----------
    task_space:
        The ``task_space`` given.
    default_task:
        The task used before the first one is given (float64, shape ``(d,)``).
    apply_at:
        When the task is applied, ``"before_reset"`` or ``"after_reset"``.
    """

    def __init__(
        self,
        env: gym.Env,
        task_space: TaskSpace,
        setters: Mapping[str, Setter] | None = None,
        *,
        default_task: ArrayLike | None = None,
        apply_at: str = "before_reset",
    ):
        # Recorded so that env.spec can rebuild this wrapper (gymnasium's check_env does).
        gym.utils.RecordConstructorArgs.__init__(
            self,
            task_space=task_space,
            setters=setters,
            default_task=default_task,
            apply_at=apply_at,
            _disable_deepcopy=True,
        )
        if not isinstance(env, gym.Env):
            raise TypeError(
                f"TaskParams needs a gymnasium.Env to wrap, got {type(env).__name__}: {env!r}"
            )
        super().__init__(env)
        if not isinstance(task_space, TaskSpace):
            raise TypeError(
                f"task_space must be a spalp.TaskSpace, got {type(task_space).__name__}: "
                f"{task_space!r}"
            )
        if apply_at not in _APPLY_AT:
            raise ValueError(f"apply_at must be one of {_APPLY_AT}, got {apply_at!r}")
        self.task_space = task_space
        self.apply_at = apply_at
        self._setters = _build_setters(env.unwrapped, task_space, setters)
        if default_task is None:
            default = (task_space.low + task_space.high) / 2.0
        else:
            default = task_space.check(default_task, what="default_task")
        default.setflags(write=False)
        self.default_task = default
        self._task = default.copy()

    @property
    def task(self) -> np.ndarray:
        """The task in force (a copy, float64, shape ``(d,)``)."""
        return self._task.copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Apply the task of ``options["task"]`` (or the last one), then reset the env."""
        options = reset_options(options, "TaskParams.reset")
        task = options.pop("task", None)
        if task is not None:
            self._task = self.task_space.check(task)
        if self.apply_at == "before_reset":
            self._apply(self._task)
        obs, info = self.env.reset(seed=seed, options=options or None)
        if self.apply_at == "after_reset":
            self._apply(self._task)
        info = dict(info)
        info["task"] = self._task.copy()
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        info["task"] = self._task.copy()
        return obs, reward, terminated, truncated, info

    def _apply(self, task: np.ndarray) -> None:
        target = self.env.unwrapped
        for setter, value in zip(self._setters, task.tolist(), strict=True):
            setter(target, value)


class _AttributeSetter:
    """Sets the attribute at a dotted ``path`` (resolved at each call) of an object."""

    def __init__(self, path: str):
        self.path = path
        *self._parents, self._leaf = path.split(".")

    def target(self, root: Any) -> tuple[Any, str]:
        """``(the object holding the attribute, the attribute's name)`` on ``root`` now."""
        for part in self._parents:
            root = getattr(root, part)
        return root, self._leaf

    def __call__(self, target: Any, value: float) -> None:
        for part in self._parents:
            target = getattr(target, part)
        setattr(target, self._leaf, value)

    def check(self, root: Any, name: str) -> None:
        """Raise ``ValueError`` unless every attribute of the path exists on ``root``."""
        obj = root
        for i, part in enumerate(self.path.split(".")):
            if not part.isidentifier() or not hasattr(obj, part):
                reached = ".".join(["env.unwrapped", *self.path.split(".")[:i]])
                raise ValueError(
                    f"setter of task dimension {name!r}: {reached} ({type(obj).__name__}) has no "
                    f"attribute {part!r} (path {self.path!r}); map {name!r} to an existing "
                    "attribute of env.unwrapped or to a function f(env, value)"
                )
            obj = getattr(obj, part)


def _build_setters(
    root: Any, space: TaskSpace, setters: Mapping[str, Setter] | None
) -> tuple[Callable[[Any, float], None], ...]:
    """One callable per task dimension, in the order of ``space.names``."""
    repeated = sorted({n for i, n in enumerate(space.names) if n in space.names[:i]})
    if repeated:
        raise ValueError(
            f"TaskParams needs distinct task dimension names, got {list(space.names)} "
            f"({repeated} repeated): each name maps one parameter"
        )
    if setters is None:
        setters = {name: name for name in space.names}
    elif not isinstance(setters, Mapping):
        raise TypeError(f"setters must be a mapping name -> setter or None, got {setters!r}")
    missing = [n for n in space.names if n not in setters]
    unknown = sorted(str(k) for k in setters if k not in space.names)
    if missing or unknown:
        raise ValueError(
            f"setters must map exactly the task dimensions {list(space.names)}; "
            f"missing {missing}, unknown {unknown}"
        )
    built = tuple(_one_setter(root, name, setters[name]) for name in space.names)
    _check_distinct_targets(root, space.names, built)
    return built


def _check_distinct_targets(
    root: Any, names: tuple[str, ...], setters: tuple[Callable[[Any, float], None], ...]
) -> None:
    """Refuse two dimensions setting one parameter: the second would overwrite the first, and
    ``info["task"]`` would report a value the env does not run."""
    seen: dict[Any, int] = {}
    holders = []  # keeps the objects alive while their ids are compared
    shown = []
    for i, setter in enumerate(setters):
        if isinstance(setter, _AttributeSetter):
            holder, leaf = setter.target(root)
            holders.append(holder)
            key: Any = ("attribute", id(holder), leaf)
            shown.append(f"env.unwrapped.{setter.path}")
        else:
            key = ("function", id(setter))
            shown.append(f"function {setter!r}")
        if key in seen:
            j = seen[key]
            raise ValueError(
                f"task dimensions {j} ({names[j]!r}: {shown[j]}) and {i} ({names[i]!r}: "
                f"{shown[i]}) set the same parameter, so the second would overwrite the first; "
                "map each task dimension to its own attribute or function"
            )
        seen[key] = i


def _one_setter(root: Any, name: str, setter: Setter) -> Callable[[Any, float], None]:
    if isinstance(setter, str):
        attribute = _AttributeSetter(setter)
        attribute.check(root, name)
        return attribute
    if callable(setter):
        return setter
    raise TypeError(
        f"setter of task dimension {name!r} must be an attribute path (str) or a function "
        f"f(env, value), got {setter!r}"
    )
