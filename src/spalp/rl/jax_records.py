"""The run directories of ``jax-ppo`` runs (:mod:`spalp.rl.jax_runs`): opening, checking,
writing.

A run directory holds what the SB3 path's does (``format.json``, ``run.json``,
``test_set.json``, ``evaluation.csv`` with the target and uniform sets, ``fits.csv`` /
``mixtures.npz``, ``checkpoints/``, ``summary.json`` last) plus ``training.csv`` (one row per
PPO iteration: :data:`TRAINING_COLUMNS`) and ``teacher_state.npz`` (the final teacher).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spalp.records import (
    CHECKPOINTS,
    EVALUATION,
    SETTINGS,
    SUMMARY,
    TEACHER_STATE,
    TEST_SET,
    TRAINING,
    FitLog,
    evaluation_metrics,
    read_csv,
    read_json,
    teacher_label,
    write_csv,
    write_format,
    write_json,
)
from spalp.rl.eval_logs import RateLog
from spalp.rl.profiles import get_profile
from spalp.rl.teachers import make_teacher
from spalp.rl.test_sets import first_tasks
from spalp.teachers import Teacher, get_class

__all__ = [
    "ALGO",
    "FIXED",
    "JAX_TEACHER_OPTIONS",
    "TRAINING_COLUMNS",
    "VALUE_TEACHERS",
    "JaxRun",
    "RunState",
    "iteration_steps",
    "open_run",
    "read_history",
    "test_sets",
    "write_end",
    "write_history",
    "write_start",
]

ALGO = "jax-ppo"
PROFILE = "point-mass"
#: Teachers whose episodes carry the critic's value of their first observation (``value=``):
#: SPDL's performance estimate, as the reference computes it (``teacher_value="return"`` in
#: :func:`train_runs` feeds them the observed discounted return only).
VALUE_TEACHERS = ("spdl",)
#: Options of the point-mass profile's teachers that differ on this path: SPDL ends its
#: iterations at each PPO rollout (:meth:`~spalp.teachers.Teacher.end_iteration`), as the
#: reference's callback does, instead of every 20 episodes.
JAX_TEACHER_OPTIONS: dict[str, dict[str, Any]] = {"spdl": {"update_every": None}}
TRAINING_COLUMNS = ("step", "n_episodes", "mean_return", "success_rate", "policy_loss",
                    "value_loss", "entropy")  # fmt: skip
#: Settings a resumed run must keep.
FIXED = ("env", "algo", "teacher", "teacher_options", "seed", "n_envs", "width", "ppo",
         "eval_every", "evaluation", "teacher_value")  # fmt: skip


@dataclass(frozen=True)
class JaxRun:
    """One run of a batch: the teacher (a registered name), its options (``None``: the point-mass
    profile's), the seed (of the teacher, the network initialisation and the student's PRNG key)
    and the run directory."""

    teacher: str
    seed: int
    out: Path
    options: dict[str, Any] | None = None


@dataclass
class RunState:
    """One run's host-side state during a session."""

    spec: JaxRun
    settings: dict[str, Any]
    teacher: Teacher
    log: RateLog
    fits: FitLog
    in_flight: dict[int, np.ndarray] = field(default_factory=dict)
    started: int = 0
    history: list[dict[str, float]] = field(default_factory=list)
    step: int = 0

    @property
    def run_dir(self) -> Path:
        return self.spec.out

    def on_fit(self, record: Any) -> None:
        self.fits(record)
        self.fits.rows[-1]["step"] = float(self.step)
        self.fits.flush()


# --------------------------------------------------------------------------- opening runs
def open_run(
    spec: JaxRun, settings: dict[str, Any], resume: bool
) -> tuple[RunState, list[int] | None]:
    """The run's host state (a fresh teacher) and the steps of its complete checkpoints
    (``None``: the directory holds no run yet). Reads and checks; writes nothing."""
    from spalp.rl.jax_checkpoints import complete_steps

    profile = get_profile(PROFILE)
    name = get_class(spec.teacher).name
    if spec.options is None:
        options = {**profile.teacher_options.get(name, {}), **JAX_TEACHER_OPTIONS.get(name, {})}
    else:
        options = dict(spec.options)
    params = inspect.signature(get_class(name).__init__).parameters
    if "reward_range" in params and "reward_range" not in options:
        options["reward_range"] = list(profile.reward_range)
    own = {**settings, "teacher": name, "seed": int(spec.seed),
           "teacher_options": _plain(options)}  # fmt: skip
    run_dir = Path(spec.out)
    stored = run_dir / SETTINGS
    steps = None
    if stored.is_file():
        if not resume:
            raise ValueError(f"{run_dir} already holds a run; resume it or choose another --out")
        _check_same(read_json(stored), own, run_dir)
        steps = complete_steps(run_dir / CHECKPOINTS)
    teacher = make_teacher(profile, name, options, int(spec.seed))
    log = RateLog(run_dir / EVALUATION, list(profile.test_sets), prefix=profile.rate_name,
                  return_name="mean_discounted_return")  # fmt: skip
    run = RunState(spec, own, teacher, log, FitLog(run_dir, profile.task_space))
    return run, steps


def _plain(value: Any) -> Any:
    """Options as JSON reads them back (tuples as lists)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _check_same(stored: dict[str, Any], own: dict[str, Any], run_dir: Path) -> None:
    for key in FIXED:
        if stored.get(key) != own[key]:
            raise ValueError(
                f"cannot resume {run_dir}: its {key} is {stored.get(key)!r} ({run_dir / SETTINGS})"
                f", this run's is {own[key]!r}"
            )


def test_sets() -> dict[str, np.ndarray]:
    profile = get_profile(PROFILE)
    return {key: first_tasks(name, None, profile.name) for key, name in profile.test_sets.items()}


def write_start(run: RunState, steps: int, sets: dict[str, np.ndarray]) -> None:
    """``format.json``, ``run.json``, ``test_set.json``; an earlier ``summary.json`` removed."""
    run.run_dir.mkdir(parents=True, exist_ok=True)
    write_format(run.run_dir, PROFILE)
    (run.run_dir / SUMMARY).unlink(missing_ok=True)
    profile = get_profile(PROFILE)
    write_json(run.run_dir / SETTINGS, {**run.settings, "steps": steps,
                                        "env_id": profile.env_id})  # fmt: skip
    write_json(run.run_dir / TEST_SET, {
        "metric": profile.metric, "names": list(profile.task_space.names), "threshold": None,
        "sets": {name: tasks.tolist() for name, tasks in sets.items()},
    })  # fmt: skip


def write_end(run: RunState) -> None:
    """The final teacher and ``summary.json`` (last: the run is complete)."""
    run.teacher.save(run.run_dir / TEACHER_STATE)
    label = teacher_label(run.teacher.name, run.settings["teacher_options"])
    write_json(run.run_dir / SUMMARY, {
        **evaluation_metrics(run.run_dir), "kind": PROFILE, "teacher": run.teacher.name,
        "seed": run.settings["seed"], "episodes": run.step, "algo": ALGO,
        "labels": {"env": PROFILE, "teacher": label},
    })  # fmt: skip


def write_history(run: RunState) -> None:
    rows = [[row[c] for c in TRAINING_COLUMNS] for row in run.history]
    write_csv(run.run_dir / TRAINING, TRAINING_COLUMNS, rows)


def read_history(run: RunState, step: int) -> list[dict[str, float]]:
    path = run.run_dir / TRAINING
    if not path.is_file():
        raise ValueError(f"cannot resume {run.run_dir}: {path} is missing")
    cols = read_csv(path, TRAINING_COLUMNS)
    keep = cols["step"] <= step
    rows = [{c: float(cols[c][i]) for c in TRAINING_COLUMNS} for i in np.flatnonzero(keep)]
    if len(rows) != step // iteration_steps(run):
        raise ValueError(f"cannot resume {run.run_dir}: {path} does not hold the rows up to "
                         f"step {step}; the run is damaged")  # fmt: skip
    return rows


def iteration_steps(run: RunState) -> int:
    """Env steps per iteration of ``run``."""
    return int(run.settings["ppo"]["n_steps"]) * int(run.settings["n_envs"])
