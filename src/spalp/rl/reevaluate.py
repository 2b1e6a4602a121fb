"""A finished (or running) run's evaluations: re-running the test sets, reading the last row."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from spalp.rl.config import TRAIN_ARGS, resolve_config
from spalp.rl.evaluator import Evaluator
from spalp.rl.gym_profiles import profile_of_run
from spalp.rl.metrics import EvaluationResult, SuccessEvaluation
from spalp.rl.run_files import CKPT_DIR, EVAL_FILE, REEVAL_FILE, read_run_file
from spalp.rl.run_plan import stored_setting
from spalp.schema import check_value

__all__ = ["evaluate", "evaluate_run", "last_evaluation"]

Result = EvaluationResult | SuccessEvaluation


def _evaluator(
    stored: dict[str, Any], n_tasks: int | None = None, progress: bool = False
) -> Evaluator:
    """The evaluation of a run (its ``run.json``); ``n_tasks`` overrides its ``[evaluation]``."""
    profile = profile_of_run(stored)
    cfg = resolve_config(profile.sac, stored["config"], profile.ppo)
    if n_tasks is not None:
        cfg["evaluation"]["n_tasks"] = n_tasks
    return Evaluator(profile, cfg, progress=progress)


def evaluate_run(
    run_dir: str | os.PathLike[str], *, n_tasks: int | None = None, progress: bool = False
) -> tuple[int, Result]:
    """Re-run the test sets on the newest checkpoint of ``run_dir``: ``(its step, result)``.

    The row is appended to ``RUN_DIR/reevaluation.csv`` (same columns as ``evaluation.csv``).
    ``n_tasks`` overrides the run's ``[evaluation] n_tasks`` (per test set); ``progress`` shows
    each test set's finished episodes.
    """
    from spalp.rl.checkpoints import latest_checkpoint, load_model_file
    from spalp.rl.students import get_student

    run_dir = Path(run_dir)
    stored = read_run_file(run_dir)
    student = get_student(stored_setting(stored, "algo"))
    if student.sb3_class is None:
        raise ValueError(
            f"{run_dir} is a {student.name} run: it saves no Stable-Baselines3 model to re-run; "
            "its evaluations are in evaluation.csv"
        )
    checkpoint = latest_checkpoint(run_dir / CKPT_DIR)
    if checkpoint is None:
        raise ValueError(f"{run_dir} has no checkpoint to evaluate yet")
    n_tasks = check_value(n_tasks, TRAIN_ARGS["n_tasks"], "n_tasks")
    evaluator = _evaluator(stored, n_tasks, progress)
    log = evaluator.log(run_dir / REEVAL_FILE)
    model_class = student.model_class()
    model = load_model_file(model_class, checkpoint["model"])
    result = evaluator(model)
    log.append(int(checkpoint["step"]), result)
    return int(checkpoint["step"]), result


def evaluate(
    run_dir: str | os.PathLike[str], *, n_tasks: int | None = None, progress: bool = False
) -> Result:
    """Re-run the test set on the newest saved model of ``run_dir``.

    The row (step of the checkpoint) is appended to ``RUN_DIR/reevaluation.csv`` (same columns as
    ``evaluation.csv``); returns the :class:`~spalp.rl.metrics.EvaluationResult` (mastery metric)
    or :class:`~spalp.rl.metrics.SuccessEvaluation` (success metric, ball catching).
    ``n_tasks`` overrides the run's ``[evaluation] n_tasks`` (per test set).
    """
    return evaluate_run(run_dir, n_tasks=n_tasks, progress=progress)[1]


def last_evaluation(run_dir: str | os.PathLike[str]) -> tuple[int, str] | None:
    """``(step, the row in words)`` of the newest row of ``RUN_DIR/evaluation.csv``, or ``None``."""
    run_dir = Path(run_dir)
    log = _evaluator(read_run_file(run_dir)).log(run_dir / EVAL_FILE)
    row = log.last_row()
    return None if row is None else (int(row["step"]), log.summary(row))
