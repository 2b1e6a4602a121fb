"""Environments for curriculum learning.

- :class:`HypercubeEnv`: the toy hypercube of Portelas et al. (2019), extended as in the SPALP paper
  (pure numpy, no Gymnasium needed).
- ``spalp/StumpTracks-v0``: BipedalWalker with a parametric terrain of stumps (``rl`` extra).
- ``spalp/BallCatching-v0``: a MuJoCo arm catching thrown balls (``mujoco`` extra).

Importing this package registers the two Gymnasium ids when Gymnasium is installed; the simulators
themselves are imported only when an environment is made.
"""

from __future__ import annotations

from typing import Any

__all__ = ["HypercubeEnv", "register_envs"]

_GYM_IDS = {
    "spalp/StumpTracks-v0": "spalp.envs.stump_tracks:StumpTracksEnv",
    "spalp/BallCatching-v0": "spalp.envs.ball_catching:BallCatchingEnv",
}
_MAX_STEPS = {"spalp/StumpTracks-v0": 2000, "spalp/BallCatching-v0": 200}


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


def __getattr__(name: str) -> Any:
    if name == "HypercubeEnv":
        from spalp.envs.hypercube import HypercubeEnv

        return HypercubeEnv
    raise AttributeError(f"module 'spalp.envs' has no attribute {name!r}")


register_envs()
