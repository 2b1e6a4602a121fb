"""The profile's Gymnasium env: its ``gym.make`` arguments, making it, checking it once.

The training env gets the profile's ``env_kwargs``, the config's ``[env] kwargs`` and ``[env]
max_episode_steps``; test episodes may have their own limit (``[evaluation] max_episode_steps``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from spalp.rl.profiles import TrainingProfile

if TYPE_CHECKING:
    import gymnasium as gym

__all__ = ["ProfileEnv", "check_env", "env_kwargs", "make_env"]


def env_kwargs(cfg: dict[str, Any], profile: TrainingProfile, *, evaluation: bool) -> dict:
    """``gym.make`` keyword arguments of the training env (or of test episodes, ``evaluation``)."""
    kwargs = {**profile.env_kwargs, **cfg["env"]["kwargs"]}
    limit = cfg["env"]["max_episode_steps"]
    if evaluation and cfg["evaluation"]["max_episode_steps"] is not None:
        limit = cfg["evaluation"]["max_episode_steps"]
    if limit is not None:
        kwargs["max_episode_steps"] = limit
    return kwargs


def make_env(profile: TrainingProfile, kwargs: dict[str, Any]) -> gym.Env:
    """``gym.make(profile.env_id, **kwargs)`` (after registering spalp's ids), in
    :class:`~spalp.envs.task_params.TaskParams` when the profile says ``task_params``."""
    return ProfileEnv(profile, kwargs)()


class ProfileEnv:
    """A picklable no-argument factory of a profile's env (for subprocess env workers)."""

    def __init__(self, profile: TrainingProfile, kwargs: dict[str, Any]):
        self.env_id, self.kwargs = profile.env_id, dict(kwargs)
        self.task_space = profile.task_space if profile.task_params else None

    def __call__(self) -> gym.Env:
        import gymnasium as gym

        import spalp.envs  # noqa: F401 - registers the spalp ids

        env = gym.make(self.env_id, **self.kwargs)
        if self.task_space is None:
            return env
        from spalp.envs.task_params import TaskParams

        return TaskParams(env, self.task_space)


def check_env(profile: TrainingProfile, cfg: dict[str, Any]) -> int | None:
    """Make the training env once; ``ValueError`` if its task space is not the profile's.

    Returns the most env steps an episode can last (the smaller of the Gymnasium time limit and
    the env's own ``max_episode_steps``), or ``None`` when neither is known.
    """
    probe = make_env(profile, env_kwargs(cfg, profile, evaluation=False))
    env_space = getattr(probe.unwrapped, "task_space", None)
    spec = getattr(probe, "spec", None)
    limits = [getattr(spec, "max_episode_steps", None)]
    limits.append(getattr(probe.unwrapped, "max_episode_steps", None))
    probe.close()
    # The profile's task space must be the env's (a mismatch would silently clip tasks).
    if env_space is not None and env_space != profile.task_space:
        raise ValueError(
            f"profile {profile.name!r} declares {profile.task_space!r}, the env has {env_space!r}"
        )
    known = [int(n) for n in limits if isinstance(n, int) and n > 0]
    return min(known) if known else None
