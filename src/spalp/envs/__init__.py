"""Environments for curriculum learning.

- :class:`HypercubeEnv`: the toy hypercube of Portelas et al. (2019), extended as in the SPALP paper
  (pure numpy, no Gymnasium needed).
- ``spalp/StumpTracks-v0``: BipedalWalker with a parametric terrain of stumps (``rl`` extra).
- ``spalp/BallCatching-v0``: a MuJoCo arm catching thrown balls (``mujoco`` extra).
- ``spalp/PointMass-v0``: Klink et al.'s contextual point mass passing a gate (numpy only;
  :class:`PointMassEnv` and its context distributions are in :mod:`spalp.envs.point_mass`).
- :class:`TaskParams`: makes any Gymnasium env task-settable by mapping a task space's named
  dimensions onto the env's attributes or setter functions (imports Gymnasium when first used).

Importing this package registers the Gymnasium ids when Gymnasium is installed, without
importing Gymnasium itself: if it is not imported yet, the ids are registered the moment it is
(so ``import spalp.envs`` stays light, and ``gymnasium.make("spalp/...")`` works after it in
either order). The simulators are imported only when an environment is made.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
from typing import Any

__all__ = ["HypercubeEnv", "PointMassEnv", "TaskParams", "register_envs"]

_GYM_IDS = {
    "spalp/StumpTracks-v0": "spalp.envs.stump_tracks:StumpTracksEnv",
    "spalp/BallCatching-v0": "spalp.envs.ball_catching:BallCatchingEnv",
    "spalp/PointMass-v0": "spalp.envs.point_mass:PointMassEnv",
}
_MAX_STEPS = {
    "spalp/StumpTracks-v0": 2000,
    "spalp/BallCatching-v0": 200,
    "spalp/PointMass-v0": 100,
}


def register_envs() -> None:
    """Register spalp's Gymnasium environments (idempotent; a no-op without Gymnasium)."""
    try:
        import gymnasium
    except ImportError:
        return
    for env_id, entry_point in _GYM_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id, entry_point=entry_point, max_episode_steps=_MAX_STEPS[env_id]
            )


class _RegisterAfterImport(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds ``gymnasium`` like the other finders do, and registers spalp's ids once it ran."""

    def __init__(self) -> None:
        self._loader: Any = None

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname != "gymnasium":
            return None
        for finder in sys.meta_path:  # the spec the other finders would give
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                break
        else:
            return None
        if spec.loader is not None:
            self._loader, spec.loader = spec.loader, self
        return spec

    def create_module(self, spec: Any) -> Any:
        return self._loader.create_module(spec)

    def exec_module(self, module: Any) -> None:
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        self._loader.exec_module(module)
        module.__spec__.loader = self._loader
        register_envs()


def _register_now_or_on_import() -> None:
    if "gymnasium" in sys.modules:
        register_envs()
    elif importlib.util.find_spec("gymnasium") is not None:
        if not any(isinstance(f, _RegisterAfterImport) for f in sys.meta_path):
            sys.meta_path.insert(0, _RegisterAfterImport())


def __getattr__(name: str) -> Any:
    if name == "HypercubeEnv":
        from spalp.envs.hypercube import HypercubeEnv

        return HypercubeEnv
    if name == "TaskParams":
        from spalp.envs.task_params import TaskParams

        return TaskParams
    if name == "PointMassEnv":  # imports Gymnasium
        from spalp.envs.point_mass import PointMassEnv

        return PointMassEnv
    raise AttributeError(f"module 'spalp.envs' has no attribute {name!r}")


_register_now_or_on_import()
