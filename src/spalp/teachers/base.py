"""The teacher interface shared by every curriculum algorithm, and its state files.

A teacher proposes the next task with :meth:`Teacher.sample` and learns from the outcome reported to
:meth:`Teacher.update`. It knows nothing of RL libraries: the Gymnasium / SB3 glue sits on top.

State files are ``.npz`` archives read with ``allow_pickle=False``: the arrays of the teacher plus a
JSON document (stored as a uint8 array) with the class, its constructor parameters, the task space,
scalar state and the random generator state. Nothing is ever unpickled.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from spalp._atomic import atomic_write_bytes
from spalp.tasks import TaskSpace

__all__ = ["STATE_FORMAT_VERSION", "Teacher", "TeacherStateError", "check_reward"]

#: Version of the state layout written by :meth:`Teacher.state_dict`; bumped on any change.
#: 2: neighbours follow the `nn_ties` rule (version 1 histories used another tie order).
STATE_FORMAT_VERSION = 2
_META_KEY = "__meta__"


class TeacherStateError(ValueError):
    """A teacher state (dict or file) is corrupt, truncated, or of another version or teacher."""


def check_reward(reward: Any) -> float:
    """Return ``reward`` as a float, or raise ``ValueError`` if it is not a finite real number."""
    try:
        value = float(reward)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"reward must be a finite real number, got {reward!r}") from exc
    if not math.isfinite(value):
        raise ValueError(f"reward must be finite, got {value!r}")
    return value


def _jsonable(value: Any) -> Any:
    """Convert numpy scalars / tuples to plain JSON types; non-finite floats become strings."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return {"__float__": repr(value)}
    return value


def _unjsonable(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"__float__"}:
            return float(value["__float__"])
        return {k: _unjsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_unjsonable(v) for v in value]
    return value


class Teacher(ABC):
    """Base class of all teachers.

    Parameters
    ----------
    task_space:
        The bounded task space tasks are drawn from.
    seed:
        Seed of the teacher's ``numpy.random.Generator`` (``None`` draws fresh OS entropy; ``0``
        is a seed like any other). Every random choice of the teacher flows from it.

    Subclasses implement :meth:`_sample_unit` (a task in the unit cube) and :meth:`_update` and list
    their constructor parameters in :attr:`_param_names`; array state goes through
    :meth:`_get_arrays` / :meth:`_set_arrays`, scalar state through :meth:`_get_scalars` /
    :meth:`_set_scalars`.
    """

    #: Registry name, set by :func:`spalp.teachers.register`.
    name: ClassVar[str] = ""
    #: Constructor keyword parameters (besides ``task_space`` and ``seed``), saved with the state.
    _param_names: ClassVar[tuple[str, ...]] = ()

    def __init__(self, task_space: TaskSpace, *, seed: int | None = None):
        if not isinstance(task_space, TaskSpace):
            raise TypeError(
                f"task_space must be a spalp.TaskSpace, got {type(task_space).__name__}"
            )
        if seed is not None and (isinstance(seed, bool) or int(seed) != seed or seed < 0):
            raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}")
        self.task_space = task_space
        self.seed = None if seed is None else int(seed)
        self.rng_ = np.random.default_rng(self.seed)
        self.n_episodes_ = 0

    # ------------------------------------------------------------------ public API
    def sample(self) -> np.ndarray:
        """The next task: float64 array of shape ``(d,)`` in task units, inside the bounds."""
        return self.task_space.from_unit(self._sample_unit())

    def update(self, task: ArrayLike, reward: float, **info: Any) -> None:
        """Report that an episode on ``task`` (task units, shape ``(d,)``) returned ``reward``.

        Extra keyword information (for example ``success=True``) is accepted and may be used by a
        teacher; unknown keys are ignored. Malformed tasks and NaN/infinite rewards raise
        ``ValueError`` and leave the teacher unchanged.
        """
        task_arr = self.task_space.check(task)
        value = check_reward(reward)
        self._update(self.task_space.to_unit(task_arr), value, info)
        self.n_episodes_ += 1

    def metrics(self) -> dict[str, float]:
        """Numbers worth logging now (name -> float)."""
        return {"n_episodes": float(self.n_episodes_)}

    def get_params(self) -> dict[str, Any]:
        """Constructor parameters (scikit-learn style), without ``task_space``."""
        params = {name: getattr(self, name) for name in self._param_names}
        params["seed"] = self.seed
        return params

    # ------------------------------------------------------------------ hooks
    @abstractmethod
    def _sample_unit(self) -> np.ndarray:
        """A task in the unit cube, shape ``(d,)``."""

    @abstractmethod
    def _update(self, unit_task: np.ndarray, reward: float, info: dict[str, Any]) -> None:
        """Learn from an episode; ``unit_task`` is validated and in the unit cube."""

    def _get_scalars(self) -> dict[str, Any]:
        return {}

    def _set_scalars(self, scalars: dict[str, Any]) -> None:  # noqa: B027 - optional hook
        pass

    def _get_arrays(self) -> dict[str, np.ndarray]:
        return {}

    def _set_arrays(self, arrays: dict[str, np.ndarray]) -> None:  # noqa: B027 - optional hook
        pass

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """The complete state: ``{"meta": <JSON-able dict>, "arrays": {name: ndarray}}``.

        Loading it into a fresh teacher with :meth:`load_state_dict` continues bit-for-bit like
        this one (same future tasks for the same future rewards).
        """
        meta = {
            "format_version": STATE_FORMAT_VERSION,
            "teacher": type(self).name,
            "class": type(self).__name__,
            "task_space": self.task_space.to_dict(),
            "params": self.get_params(),
            "n_episodes": self.n_episodes_,
            "rng": self.rng_.bit_generator.state,
            "scalars": self._get_scalars(),
        }
        arrays = {k: np.array(v, copy=True) for k, v in self._get_arrays().items()}
        return {"meta": _jsonable(meta), "arrays": arrays}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a state produced by :meth:`state_dict` of a teacher of the same kind and space.

        Raises :class:`TeacherStateError` if the state is of another version, another teacher class,
        another task space or other constructor parameters, or is incomplete.
        """
        try:
            meta = _unjsonable(state["meta"])
            arrays = dict(state["arrays"])
            version = meta["format_version"]
        except (KeyError, TypeError) as exc:
            raise TeacherStateError(f"not a teacher state: missing {exc}") from exc
        if version != STATE_FORMAT_VERSION:
            raise TeacherStateError(
                f"teacher state format version {version!r} is not supported (this spalp reads "
                f"version {STATE_FORMAT_VERSION})"
            )
        if meta.get("class") != type(self).__name__:
            raise TeacherStateError(
                f"state is of a {meta.get('class')!r} teacher, cannot load it into "
                f"{type(self).__name__}"
            )
        try:
            space = TaskSpace.from_dict(meta["task_space"])
        except (KeyError, ValueError) as exc:
            raise TeacherStateError(f"state has a malformed task space: {exc}") from exc
        if space != self.task_space:
            raise TeacherStateError(
                f"state was saved for {space!r}, this teacher has {self.task_space!r}"
            )
        params = _jsonable(self.get_params())
        if _jsonable(meta.get("params")) != params:
            raise TeacherStateError(
                f"state was saved with parameters {meta.get('params')!r}, "
                f"this teacher has {params!r}"
            )
        backup = self.state_dict() if self.n_episodes_ else None
        try:
            rng = np.random.default_rng()
            rng.bit_generator.state = meta["rng"]
            self._set_arrays(arrays)
            self._set_scalars(meta["scalars"])
            self.n_episodes_ = int(meta["n_episodes"])
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
            # Leave the teacher as it was, not half-loaded.
            if backup is not None:
                self._set_arrays(backup["arrays"])
                self._set_scalars(_unjsonable(backup["meta"])["scalars"])
            raise TeacherStateError(f"teacher state is incomplete or malformed: {exc!r}") from exc
        self.rng_ = rng

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the state to ``path`` (``.npz``) atomically; returns the path written."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        state = self.state_dict()
        payload = dict(state["arrays"])
        if _META_KEY in payload:
            raise ValueError(f"array name {_META_KEY!r} is reserved")
        payload[_META_KEY] = np.frombuffer(json.dumps(state["meta"]).encode("utf-8"), np.uint8)
        buffer = io.BytesIO()
        np.savez(buffer, **payload)
        return atomic_write_bytes(path, buffer.getvalue())

    @staticmethod
    def read_state(path: str | os.PathLike[str]) -> dict[str, Any]:
        """Read a state file written by :meth:`save` (no pickle); raises TeacherStateError."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no teacher state file at {path}")
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError) as exc:
            raise TeacherStateError(
                f"teacher state file {path} is corrupt or truncated: {exc}"
            ) from exc
        # np.load hands back raw bytes for zip members that are not .npy arrays.
        not_arrays = sorted(k for k, v in arrays.items() if not isinstance(v, np.ndarray))
        if not_arrays:
            raise TeacherStateError(
                f"teacher state file {path} is corrupt: members {not_arrays} are not arrays"
            )
        if _META_KEY not in arrays:
            raise TeacherStateError(f"{path} is not a spalp teacher state (no metadata)")
        try:
            meta = json.loads(arrays.pop(_META_KEY).tobytes().decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise TeacherStateError(f"teacher state file {path} has corrupt metadata") from exc
        if not isinstance(meta, dict):
            raise TeacherStateError(f"teacher state file {path} has corrupt metadata")
        return {"meta": meta, "arrays": arrays}

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Teacher:
        """Rebuild a teacher from a file written by :meth:`save` (its class, space and parameters).

        Called on a concrete class, the file must hold a teacher of that class.
        """
        from spalp.teachers.registry import get_class

        state = cls.read_state(path)
        meta = state["meta"]
        try:
            teacher_cls = get_class(meta["teacher"])
            space = TaskSpace.from_dict(meta["task_space"])
            params = _unjsonable(meta["params"])
        except (KeyError, ValueError, TypeError) as exc:
            raise TeacherStateError(f"teacher state file {path} is malformed: {exc}") from exc
        if cls is not Teacher and not issubclass(teacher_cls, cls):
            raise TeacherStateError(
                f"{path} holds a {teacher_cls.__name__} teacher, not a {cls.__name__}"
            )
        try:
            teacher = teacher_cls(space, **params)
        except (TypeError, ValueError) as exc:
            raise TeacherStateError(f"teacher state file {path} has bad parameters: {exc}") from exc
        teacher.load_state_dict(state)
        return teacher

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({self.task_space!r}, {args})"
