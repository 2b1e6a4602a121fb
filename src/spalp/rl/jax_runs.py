"""Batches of ``jax-ppo`` point-mass runs: many (teacher, seed) runs vmapped in one process.

Each run has its own host-side teacher and its own run directory in the records format of the
SB3 path (``format.json``, ``run.json``, ``test_set.json``, ``evaluation.csv`` with the target and
uniform test sets, ``fits.csv`` / ``mixtures.npz``, ``training.csv``, ``checkpoints/``,
``teacher_state.npz``, ``summary.json`` last), so ``spalp results``, ``spalp plot`` and
:mod:`spalp.experiments.data` read it as any training run.

The runs are cut, in the order given, into batches of ``width`` runs; a batch's parameters,
optimiser states and envs are stacked along a leading axis and every rollout, update and
evaluation runs once for the whole batch (``jax.vmap`` of :func:`spalp.rl.jax_ppo.rollout`,
:func:`~spalp.rl.jax_ppo.update`). A batch with fewer runs is padded to ``width`` by repeating
its last run (same inputs, same key: the copies compute the same numbers and are dropped), so
every batch has the same shapes. XLA's kernels depend on the shapes only: a run's numbers
depend on its seed, teacher, settings and ``width``, not on the other runs of its batch
(``tests/test_jax_runs.py`` checks it); runs of another ``width`` agree to float32 rounding at
the first update and then part, as runs on two CPUs do. ``run.json`` records the width.

Per iteration, for every run of a batch: the teacher draws the rollout's task queue
(:meth:`~spalp.teachers.Teacher.sample_batch`), the batch's rollout runs, each teacher gets its
finished episodes in completion order (:meth:`~spalp.teachers.Teacher.update_batch`, infos
``success`` and, for teachers in :data:`VALUE_TEACHERS`, ``value``: the critic's value of the
episode's first observation, from the parameters of that rollout), then
:meth:`~spalp.teachers.Teacher.end_iteration`, then the PPO update. Every ``eval_every`` env
steps (and at the end) the batch is evaluated (:mod:`spalp.rl.jax_eval`) and each run
checkpointed (:mod:`spalp.rl.jax_checkpoints`). ``resume=True`` continues a batch from the
newest checkpoint all its runs have: bit for bit the uninterrupted runs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spalp.records import CHECKPOINTS
from spalp.rl.jax_records import (
    ALGO,
    PROFILE,
    JaxRun,
    RunState,
    open_run,
    read_history,
    test_sets,
    write_end,
    write_start,
)
from spalp.rl.profiles import get_profile
from spalp.rl.run_files import run_lock
from spalp.rl.teachers import start_teacher
from spalp.schema import check_int
from spalp.teachers import get_class

__all__ = ["ALGO", "JaxRun", "train_runs"]


def train_runs(
    runs: list[JaxRun],
    *,
    steps: int,
    eval_every: int,
    n_envs: int = 1,
    width: int = 1,
    config: Any = None,
    resume: bool = False,
    teacher_value: str = "critic",
    eval_seed: int = 0,
    progress: bool = True,
    user_config: dict[str, Any] | None = None,
) -> list[Path]:
    """Train ``runs`` with the ``jax-ppo`` student; returns their run directories.

    ``steps``: env steps per run, rounded up to whole iterations of ``n_steps * n_envs``;
    ``eval_every``: env steps between evaluations, a multiple of that; ``width``: runs per
    vmapped batch; ``config``: a :class:`~spalp.rl.jax_ppo.PPOConfig` (its ``n_envs`` must be
    ``n_envs``) or ``None`` for the reference settings; ``resume``: continue the runs from their
    checkpoints (a complete run is left as it is; a batch none of whose runs has started starts
    fresh); ``teacher_value``: ``"critic"`` or ``"return"`` (see
    :data:`~spalp.rl.jax_records.VALUE_TEACHERS`); ``eval_seed``: the evaluations' PRNG seed;
    ``user_config``: the config sections the runs were given (``run.json``'s ``config``).
    """
    from spalp.rl import jax_ppo

    cfg = jax_ppo.PPOConfig(n_envs=n_envs) if config is None else config
    steps, eval_every, width = _check_counts(steps, eval_every, width, n_envs, cfg)
    if teacher_value not in ("critic", "return"):
        raise ValueError(f"teacher_value must be 'critic' or 'return', got {teacher_value!r}")
    _check_distinct(runs)
    settings = {
        "env": PROFILE, "algo": ALGO, "n_envs": int(n_envs), "width": width,
        "ppo": dataclasses.asdict(cfg), "eval_every": eval_every, "teacher_value": teacher_value,
        "evaluation": {"seed": check_int("eval_seed", eval_seed, ge=0)},
        "config": dict(user_config or {}),
    }  # fmt: skip
    settings["ppo"]["hidden"] = list(cfg.hidden)
    n_batches = math.ceil(len(runs) / width)
    for b in range(n_batches):
        batch = runs[b * width : (b + 1) * width]
        with contextlib.ExitStack() as stack:
            for run in batch:
                stack.enter_context(run_lock(Path(run.out), resume=False))
            session = _Session(
                settings, steps, eval_every, width, cfg, progress, f"{b + 1}/{n_batches}"
            )
            _train_batch(batch, session, resume)
    return [Path(run.out) for run in runs]


@dataclass(frozen=True)
class _Session:
    settings: dict[str, Any]
    steps: int
    eval_every: int
    width: int
    cfg: Any
    progress: bool
    label: str


def _check_counts(steps: Any, eval_every: Any, width: Any, n_envs: Any, cfg: Any) -> tuple:
    steps = check_int("steps", steps, ge=1)
    eval_every = check_int("eval_every", eval_every, ge=1)
    width = check_int("width", width, ge=1)
    if cfg.n_envs != check_int("n_envs", n_envs, ge=1):
        raise ValueError(f"n_envs = {n_envs} but the PPO config has n_envs = {cfg.n_envs}")
    if eval_every % cfg.batch_size:
        raise ValueError(
            f"eval_every = {eval_every} must be a multiple of the {cfg.batch_size} env steps of "
            f"an iteration (n_steps {cfg.n_steps} x n_envs {cfg.n_envs}): runs are evaluated "
            "between iterations"
        )
    return math.ceil(steps / cfg.batch_size) * cfg.batch_size, eval_every, width


def _check_distinct(runs: list[JaxRun]) -> None:
    if not runs:
        raise ValueError("train_runs needs at least one run")
    outs = [Path(run.out).resolve() for run in runs]
    if len(set(outs)) != len(outs):
        raise ValueError("two runs share a run directory")
    for run in runs:
        check_int("seed", run.seed, ge=0)
        get_class(run.teacher)  # ValueError naming the teachers


# --------------------------------------------------------------------------- one batch
def _start_step(opened: list[tuple[RunState, list[int] | None]]) -> int:
    """0 for a fresh batch, else the newest checkpoint step that every run of it has."""
    found = [steps for _, steps in opened]
    if all(s is None for s in found):
        return 0
    names = ", ".join(str(run.run_dir) for run, s in opened if s is None)
    if names:
        raise ValueError(
            f"cannot resume the batch: {names} holds no run, the others do (a batch's runs "
            "start together: were the runs or --width changed?)"
        )
    common = set.intersection(*(set(s) for s in found))  # type: ignore[arg-type]
    if not common:
        raise ValueError(
            "cannot resume the batch of "
            + ", ".join(str(r.run_dir) for r, _ in opened)
            + ": no checkpoint step is common to all of its runs"
        )
    return max(common)


def _train_batch(batch: list[JaxRun], s: _Session, resume: bool) -> None:
    """Open (every file read and checked), then write the starts, then train the batch."""
    from spalp.rl import _jax_loop as loop

    opened = [open_run(spec, s.settings, resume) for spec in batch]
    start = _start_step(opened)
    runs = [run for run, _ in opened]
    if start >= s.steps and all((r.run_dir / "summary.json").is_file() for r in runs):
        return  # complete
    sets = test_sets()
    students = [_restore(run, start, s) if start else _fresh(run, s) for run in runs]
    for run in runs:
        write_start(run, max(s.steps, start), sets)
        run.log.truncate_after(start if start else -1)
        run.fits.flush()
        run.teacher.add_fit_listener(run.on_fit)
    try:
        loop.run_batch(runs, students, start, s, sets)
    finally:
        for run in runs:
            run.teacher.remove_fit_listener(run.on_fit)
    for run in runs:
        write_end(run)


def _fresh(run: RunState, s: _Session) -> Any:
    """A new run's student state; draws the first tasks (one per env) from its teacher."""
    from spalp.rl import _jax_loop as loop

    first = run.teacher.sample_batch(s.cfg.n_envs)
    run.in_flight = dict(enumerate(first))
    run.started = s.cfg.n_envs
    return loop.new_student(int(run.settings["seed"]), first, s.cfg)


def _restore(run: RunState, step: int, s: _Session) -> Any:
    """The student, teacher, tasks in flight, logs of the run's checkpoint at ``step``."""
    from spalp.rl import _jax_loop as loop
    from spalp.rl.jax_checkpoints import read_checkpoint

    template = loop.new_student(0, np.zeros((s.cfg.n_envs, 3)), s.cfg)
    ckpt = read_checkpoint(run.run_dir / CHECKPOINTS, step, template)
    state = ckpt["state"]
    profile = get_profile(PROFILE)
    run.teacher = start_teacher(
        profile, run.settings["teacher"], run.settings["teacher_options"], run.settings["seed"],
        {"teacher": ckpt["teacher_file"], "teacher_episodes": state["teacher_episodes"],
         "state_file": ckpt["teacher_file"].with_name(f"state_{step}.json")},
    )  # fmt: skip
    run.in_flight, run.started, run.step = ckpt["in_flight"], state["started"], step
    run.fits.resume(run.teacher.n_episodes_)
    run.history = read_history(run, step)
    return ckpt["student"]
