"""The students ``spalp train`` can train: Stable-Baselines3 algorithms and the JAX PPO student.

A :class:`Student` says how to build a fresh model, how to restore one from a checkpoint, which
SB3 class loads a saved model for re-evaluation, and how to sample its stochastic actions with a
``numpy.random.Generator`` (evaluations never touch torch's generator). Two are registered:
``"sac"`` (:mod:`spalp.rl.sac`, off-policy, replay buffer) and ``"ppo"`` (:mod:`spalp.rl.ppo`,
on-policy). A third, ``"jax-ppo"`` (:mod:`spalp.rl.jax_train`, the ``jax`` extra, the point mass
only), has a training loop of its own: its ``trains`` runs the whole session and its SB3 fields
are empty. A run's algorithm is a fixed setting of the run (``run.json``'s ``algo``; runs written
before it existed are SAC runs).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["STUDENTS", "Student", "check_device", "get_student", "predictor"]


@dataclass(frozen=True)
class Student:
    """One learner: ``name`` (``--algo``), its SB3 class name and its functions (see the module).

    ``new(venv, cfg, n_envs, seed, hold_position=...)`` and ``load(checkpoint, venv, cfg)`` return
    a model; ``sample(model, rng)`` returns ``predict(obs) -> actions`` with sampled actions.
    ``off_policy``: whether it has a replay buffer and a ``learning_starts`` warm-up.
    ``trains``: for a student with its own loop, ``trains(profile, teacher_key, **session)``
    runs the session and returns the run directory (the SB3 fields are then ``None``).
    """

    name: str
    sb3_class: str | None
    new: Callable[..., Any] | None
    load: Callable[..., Any] | None
    sample: Callable[[Any, np.random.Generator], Callable[[np.ndarray], np.ndarray]] | None
    off_policy: bool
    trains: Callable[..., Any] | None = None

    def model_class(self) -> Any:
        """The SB3 algorithm class (imports Stable-Baselines3)."""
        import stable_baselines3

        if self.sb3_class is None:
            raise ValueError(f"the {self.name} student saves no Stable-Baselines3 model")
        return getattr(stable_baselines3, self.sb3_class)


def _sac_sample(model: Any, rng: np.random.Generator) -> Callable[[np.ndarray], np.ndarray]:
    from spalp.rl.rollouts import sac_predictor

    return sac_predictor(model, deterministic=False, rng=rng)


def _lazy(module: str, name: str) -> Callable[..., Any]:
    """``module.name``, imported at the first call (the students' modules import SB3 lazily)."""

    def call(*args: Any, **kwargs: Any) -> Any:
        import importlib

        return getattr(importlib.import_module(module), name)(*args, **kwargs)

    call.__name__ = name
    return call


STUDENTS: dict[str, Student] = {
    "sac": Student("sac", "SAC", _lazy("spalp.rl.sac", "new_model"),
                   _lazy("spalp.rl.sac", "load_model"), _sac_sample, off_policy=True),
    "ppo": Student("ppo", "PPO", _lazy("spalp.rl.ppo", "new_model"),
                   _lazy("spalp.rl.ppo", "load_model"), _lazy("spalp.rl.ppo", "ppo_predictor"),
                   off_policy=False),
    "jax-ppo": Student("jax-ppo", None, None, None, None, off_policy=False,
                       trains=_lazy("spalp.rl.jax_train", "train_jax")),
}  # fmt: skip


def get_student(name: str) -> Student:
    """The student registered as ``name`` (``ValueError`` naming the known ones)."""
    if name not in STUDENTS:
        raise ValueError(f"unknown algo {name!r}; students: {', '.join(STUDENTS)}")
    return STUDENTS[name]


def predictor(
    model: Any, *, deterministic: bool, rng: np.random.Generator | None
) -> Callable[[np.ndarray], np.ndarray]:
    """``predict(obs) -> actions`` of any registered student's model (found by its class)."""
    if deterministic:
        return lambda obs: model.predict(obs, deterministic=True)[0]
    if rng is None:
        raise ValueError("a stochastic predictor needs a numpy.random.Generator rng")
    for student in STUDENTS.values():
        if student.sample is not None and type(model).__name__ == student.sb3_class:
            return student.sample(model, rng)
    raise ValueError(f"no registered student trains {type(model).__name__} models")


def check_device(device: str, where: str) -> None:
    """``ValueError`` unless torch can use ``device`` (``"auto"``: SB3 picks one that works).

    ``where`` says where the setting came from (``[ppo] device of config file x.toml``).
    Imports torch: call it once the cheaper checks have passed.
    """
    import torch

    if device == "auto":
        return
    try:
        dev = torch.device(device)
    except (RuntimeError, ValueError, TypeError) as exc:
        raise ValueError(f"device {device!r} from {where} is not a torch device: {exc}") from None
    reason = None
    if dev.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            reason = "torch finds no CUDA device on this machine"
        elif dev.index is not None and dev.index >= count:
            reason = f"torch finds {count} CUDA device(s), cuda:0 to cuda:{count - 1}"
    elif dev.type == "mps":
        if not torch.backends.mps.is_available():
            reason = "torch finds no MPS device on this machine"
    elif dev.type != "cpu":
        try:
            torch.empty(1, device=dev)
        except (RuntimeError, AssertionError, ValueError) as exc:
            reason = str(exc)
    if reason is not None:
        raise ValueError(f"device {device} from {where} is not available: {reason}")
