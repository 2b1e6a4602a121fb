"""Name -> teacher class registry: ``make("spalp", space, **options)`` instead of if/elif chains."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from spalp.tasks import TaskSpace

__all__ = ["available", "get_class", "make", "register"]

_REGISTRY: dict[str, type] = {}
_ALIASES: dict[str, str] = {}
T = TypeVar("T", bound=type)


def _key(name: str) -> str:
    return name.strip().lower().replace("_", "-")


def register(name: str, *aliases: str) -> Callable[[T], T]:
    """Class decorator registering a :class:`~spalp.teachers.base.Teacher` under ``name``."""

    def decorator(cls: T) -> T:
        key = _key(name)
        if key in _REGISTRY and _REGISTRY[key] is not cls:
            raise ValueError(f"a teacher is already registered as {name!r}")
        _REGISTRY[key] = cls
        cls.name = key
        for alias in aliases:
            _ALIASES[_key(alias)] = key
        return cls

    return decorator


def available() -> list[str]:
    """Registered teacher names."""
    return sorted(_REGISTRY)


def get_class(name: str) -> type:
    """The teacher class registered as ``name`` (aliases accepted, case-insensitive)."""
    if not isinstance(name, str):
        raise TypeError(f"teacher name must be a string, got {name!r}")
    key = _ALIASES.get(_key(name), _key(name))
    try:
        return _REGISTRY[key]
    except KeyError:
        raise ValueError(f"unknown teacher {name!r}; available: {', '.join(available())}") from None


def make(name: str, task_space: TaskSpace, **options: Any) -> Any:
    """Build the teacher registered as ``name`` on ``task_space`` with constructor ``options``."""
    cls = get_class(name)
    try:
        return cls(task_space, **options)
    except TypeError as exc:
        raise TypeError(f"bad options for teacher {name!r}: {exc}") from exc
