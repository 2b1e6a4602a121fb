"""The teacher of a training run: its constructor options, building it, or restoring it.

Options are layered: the profile's defaults for the teacher (``TrainingProfile.teacher_options``)
< the config's ``[teacher]`` options (for every teacher) < its ``[teacher.<name>]`` options (for
this teacher only) < ``--reward-bound``. Teachers taking a ``reward_range`` get the profile's.
"""

from __future__ import annotations

import inspect
from typing import Any

from spalp.rl.profiles import TrainingProfile
from spalp.teachers import Teacher, available, get_class, make

__all__ = ["make_teacher", "start_teacher", "teacher_options"]


def teacher_options(
    profile: TrainingProfile, teacher_name: str, reward_bound: float | None, cfg: dict[str, Any]
) -> dict[str, Any]:
    """Constructor options of ``teacher_name`` for a ``profile`` run with resolved config ``cfg``.

    ``ValueError`` for an unknown teacher, a ``[teacher.<name>]`` table naming no teacher, or a
    ``reward_bound`` for a teacher that takes none. ``reward_range`` comes back as a tuple.
    """
    cls = get_class(teacher_name)  # ValueError naming the available teachers
    params = inspect.signature(cls.__init__).parameters
    shared = {k: v for k, v in cfg["teacher"].items() if not isinstance(v, dict)}
    own = _teacher_tables(cfg["teacher"]).get(cls.name, {})
    options = {**profile.teacher_options.get(cls.name, {}), **shared, **own}
    if "reward_range" in params and "reward_range" not in options:
        if profile.reward_range is not None:
            options["reward_range"] = list(profile.reward_range)
        elif params["reward_range"].default is inspect.Parameter.empty:
            raise ValueError(
                f"the {cls.name} teacher needs the range of the episode returns (mapped to its "
                "rewards 0 and 1): pass --return-range LOW:HIGH, or set [teacher] reward_range "
                "= [low, high] in the config"
            )
    if reward_bound is not None:
        if "reward_bound" not in params:
            raise ValueError(
                f"reward_bound (--reward-bound) applies to the spalp teacher only, not to "
                f"{teacher_name!r}"
            )
        options["reward_bound"] = float(reward_bound)
    if "reward_range" in options:
        options["reward_range"] = tuple(options["reward_range"])
    return options


def _teacher_tables(section: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The ``[teacher.<name>]`` tables of a config's ``[teacher]`` section by canonical teacher
    name (an alias such as ``goalgan`` names ``goal-gan``); ``ValueError`` for a table naming no
    teacher or two tables naming the same one."""
    tables: dict[str, tuple[str, dict[str, Any]]] = {}
    for key, value in section.items():
        if not isinstance(value, dict):
            continue
        try:
            name = get_class(key).name
        except ValueError:
            raise ValueError(
                f"config: [teacher.{key}] names no teacher; teachers: {', '.join(available())}"
            ) from None
        if name in tables:
            raise ValueError(
                f"config: [teacher.{tables[name][0]}] and [teacher.{key}] both name the {name} "
                "teacher; keep one table"
            )
        tables[name] = (key, value)
    return {name: value for name, (_, value) in tables.items()}


def make_teacher(
    profile: TrainingProfile, name: str, options: dict[str, Any], seed: int
) -> Teacher:
    """A new ``name`` teacher over the profile's task space (``ValueError`` on bad options)."""
    try:
        return make(name, profile.task_space, seed=seed, **options)
    except TypeError as exc:
        raise ValueError(f"bad [teacher] options {options!r}: {exc}") from exc


def start_teacher(
    profile: TrainingProfile,
    name: str,
    options: dict[str, Any],
    seed: int,
    checkpoint: dict[str, Any] | None,
) -> Teacher:
    """The checkpoint's teacher (restored bit for bit), or a new one when ``checkpoint`` is None."""
    if checkpoint is not None:
        teacher = Teacher.load(checkpoint["teacher"])  # ValueError naming a damaged file
        if teacher.name != name or teacher.task_space != profile.task_space:
            raise ValueError(
                f"checkpoint file {checkpoint['teacher']} holds a {teacher.name!r} teacher over "
                f"{teacher.task_space}, the run trains {name!r} over {profile.task_space}; the "
                "checkpoint does not belong to this run"
            )
        if teacher.n_episodes_ != checkpoint["teacher_episodes"]:
            raise ValueError(
                f"checkpoint file {checkpoint['teacher']} holds a teacher after "
                f"{teacher.n_episodes_} episodes, {checkpoint.get('state_file', 'its state file')} "
                f"says {checkpoint['teacher_episodes']}; the checkpoint is damaged"
            )
        return teacher
    return make_teacher(profile, name, options, seed)
