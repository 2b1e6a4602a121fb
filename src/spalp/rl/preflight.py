"""Warnings before training: settings under which the run cannot do what it is named for.

- :class:`NoGradientStepWarning`: ``steps`` do not pass SAC's ``learning_starts``. SB3 trains after
  a rollout only once more than ``learning_starts`` env steps were collected, so the policy stays
  as it was built (or loaded).
- :class:`NoTeacherFitWarning`: the run may end before the teacher's first fit. ALP-GMM and SPALP
  sample tasks uniformly until their first mixture fit, after ``bootstrap`` episodes (default
  ``fit_rate``; ``first_fit_at`` of the teacher); a run without it is a "random" run. The episodes
  estimate is a lower bound: every env worker ends at least one episode per ``max_episode_steps``
  env steps (the episode limit), ``n_envs * ((steps - start) // n_envs // max_episode_steps)``
  in all. Episodes that end early (a walker falling, a ball caught) make more, so the warning says
  the fit is not guaranteed, not that it is impossible.

Both are :class:`TrainingSetupWarning` (a ``UserWarning``); ``spalp train`` prints them.
"""

from __future__ import annotations

import warnings

from spalp.teachers import Teacher

__all__ = [
    "NoGradientStepWarning",
    "NoTeacherFitWarning",
    "TrainingSetupWarning",
    "episodes_lower_bound",
    "warn_futile_settings",
]

#: Points a warning at the caller of ``spalp.rl.train.train`` (through ``_train_locked``).
_STACKLEVEL = 4


class TrainingSetupWarning(UserWarning):
    """A training run's settings defeat part of its purpose (found before training starts)."""


class NoGradientStepWarning(TrainingSetupWarning):
    """``steps`` do not pass SAC's ``learning_starts``: no gradient step will run."""


class NoTeacherFitWarning(TrainingSetupWarning):
    """The run may end before the teacher's first fit: it would sample uniformly throughout."""


def episodes_lower_bound(steps: int, n_envs: int, max_episode_steps: int) -> int:
    """Fewest episodes that ``steps`` env steps over ``n_envs`` workers end (episodes <= limit)."""
    return n_envs * ((steps // n_envs) // max_episode_steps)


def warn_futile_settings(
    *,
    steps: int,
    start: int,
    n_envs: int,
    learning_starts: int | None,
    max_episode_steps: int | None,
    teacher: Teacher,
) -> None:
    """``warnings.warn`` each futile setting of a session from env step ``start`` to ``steps``
    (``learning_starts``: SAC's warm-up, ``None`` for a student without one)."""
    if learning_starts is not None and steps <= learning_starts:
        warnings.warn(
            f"SAC takes gradient steps only after learning_starts = {learning_starts} env steps "
            f"([sac] learning_starts), and this run has steps = {steps} (--steps): no gradient "
            "step will run and the policy will not learn; raise --steps or lower learning_starts",
            NoGradientStepWarning,
            stacklevel=_STACKLEVEL,
        )
    first_fit, option = _first_fit(teacher)
    done = int(teacher.n_episodes_)
    if first_fit is None or max_episode_steps is None or done >= first_fit:
        return  # no fit to wait for, no episode limit to count with, or fitted already
    ended = episodes_lower_bound(max(0, steps - start), n_envs, max_episode_steps)
    if done + ended < first_fit:
        message = _no_fit_message(teacher, first_fit, option, done, ended, max_episode_steps,
                                  n_envs)  # fmt: skip
        warnings.warn(message, NoTeacherFitWarning, stacklevel=_STACKLEVEL)


def _first_fit(teacher: Teacher) -> tuple[int | None, str]:
    """Episodes before the teacher's first fit and the parameter that sets them, from its public
    parameters (``bootstrap``, else ``fit_rate``); ``None`` for a teacher that never fits."""
    params = teacher.get_params()
    for option in ("bootstrap", "fit_rate"):
        if params.get(option) is not None:
            return int(params[option]), option
    return None, ""


def _no_fit_message(
    teacher: Teacher, first_fit: int, option: str, done: int, ended: int, limit: int, n_envs: int
) -> str:
    more, seen = ("more ", f" (it has seen {done})") if done else ("", "")
    workers = "1 env worker" if n_envs == 1 else f"{n_envs} env workers"
    return (
        f"the {teacher.name} teacher fits its first mixture after {first_fit} episodes "
        f"([teacher] {option}), but this run guarantees only {ended} {more}episode(s){seen}: "
        f"episodes last at most {limit} env steps (the episode limit), on {workers}. Unless "
        "episodes end early, the teacher samples tasks uniformly, like 'random', for the whole "
        f"run; raise --steps or lower {option}"
    )
