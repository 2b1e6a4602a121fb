"""Training profiles: the environment-specific defaults of ``spalp train``.

A :class:`TrainingProfile` says which Gymnasium id to make, its task space, the return range used
to normalise teacher rewards, the test set and the mastery threshold of the evaluation, and the SAC
settings that differ from :data:`spalp.rl.config.SAC_DEFAULTS`. Adding an environment is one entry
in :data:`PROFILES` (or a call to :func:`register_profile`)::

    register_profile(TrainingProfile(
        name="ball-catching", env_id="spalp/BallCatching-v0",
        task_space=TaskSpace([0.125 * pi, 0.6, 0.75], [0.5 * pi, 1.1, 4.0], names=(...)),
        reward_range=(lo, hi), test_set="ball_catching_test_set.json", mastery_threshold=...,
        sac={"learning_starts": 1000, ...}))
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from spalp.tasks import TaskSpace

__all__ = ["PROFILES", "TrainingProfile", "get_profile", "register_profile"]


@dataclass(frozen=True)
class TrainingProfile:
    """Defaults for training on one environment.

    Attributes
    ----------
    name:
        Profile name used on the command line (``spalp train <name>``).
    env_id:
        Gymnasium id, made with ``gym.make(env_id, **env_kwargs)`` after ``import spalp.envs``.
    task_space:
        The env's task space (checked against ``env.unwrapped.task_space`` when it has one).
    reward_range:
        ``(low, high)`` episode returns mapped to teacher rewards 0 and 1 (clipped), passed as the
        ``reward_range`` option of teachers that take one (ALP-GMM, SPALP).
    test_set:
        File name in ``spalp/data`` of the fixed test set (see :mod:`spalp.rl.evaluation`).
    mastery_threshold:
        A test task is mastered when its deterministic episode's return is strictly above this.
    sac:
        SAC settings overriding :data:`spalp.rl.config.SAC_DEFAULTS` for this env.
    env_kwargs:
        Keyword arguments of ``gym.make``.
    teacher_options:
        Per-teacher constructor defaults for this env, ``{teacher name: {option: value}}``; the
        config's ``[teacher]`` section and ``--reward-bound`` override them.
    source:
        Where the defaults come from (shown in ``docs/training.md`` and the run's ``run.json``).
    """

    name: str
    env_id: str
    task_space: TaskSpace
    reward_range: tuple[float, float]
    test_set: str
    mastery_threshold: float
    sac: Mapping[str, Any] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    teacher_options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        lo, hi = self.reward_range
        if not float(lo) < float(hi):
            raise ValueError(f"profile {self.name!r}: reward_range needs low < high, got {lo, hi}")
        object.__setattr__(self, "sac", MappingProxyType(dict(self.sac)))
        object.__setattr__(self, "env_kwargs", MappingProxyType(dict(self.env_kwargs)))
        object.__setattr__(
            self,
            "teacher_options",
            MappingProxyType({k: dict(v) for k, v in self.teacher_options.items()}),
        )


PROFILES: dict[str, TrainingProfile] = {}


def register_profile(profile: TrainingProfile) -> TrainingProfile:
    """Add ``profile`` to :data:`PROFILES` (an existing name is an error)."""
    if profile.name in PROFILES:
        raise ValueError(f"a training profile {profile.name!r} is already registered")
    PROFILES[profile.name] = profile
    return profile


def get_profile(name: str) -> TrainingProfile:
    """The profile registered as ``name``, or the one whose ``env_id`` is ``name``."""
    if name in PROFILES:
        return PROFILES[name]
    for profile in PROFILES.values():
        if profile.env_id == name:
            return profile
    raise ValueError(
        f"unknown environment {name!r}; training profiles: {', '.join(sorted(PROFILES))} "
        f"(or their Gymnasium ids: {', '.join(p.env_id for p in PROFILES.values())})"
    )


register_profile(
    TrainingProfile(
        name="stump-tracks",
        env_id="spalp/StumpTracks-v0",
        task_space=TaskSpace([0.0, 0.0], [3.0, 6.0], names=("stump_height", "obstacle_spacing")),
        reward_range=(-150.0, 350.0),
        test_set="stump_tracks_test_set.json",
        mastery_threshold=230.0,
        sac={},  # the SAC defaults are the walker's reference settings
        # The SPALP paper's walker runs use r_b = -0.1 (its best bound there).
        teacher_options={"spalp": {"reward_bound": -0.1}},
        source="ALP-GMM paper's walker protocol (shared/reference/stump-tracks.md)",
    )
)
