"""Fixed test sets and the two evaluation metrics: "% mastered" and success (catch) rates.

A re-export of the modules that hold them, so that ``from spalp.rl.evaluation import ...`` keeps
working:

- :mod:`spalp.rl.test_sets`: the test set files (:func:`draw_test_set`, :func:`load_test_set`,
  their seeds);
- :mod:`spalp.rl.rollouts`: test episodes (:func:`sac_predictor`, :func:`evaluate_tasks`);
- :mod:`spalp.rl.metrics`: the results (:class:`EvaluationResult`: % of the test tasks
  mastered, :class:`SuccessEvaluation`: success rates such as ball catching's catch rates);
- :mod:`spalp.rl.eval_logs`: the CSV files (:class:`EvaluationLog`, :class:`RateLog`).
"""

from __future__ import annotations

from spalp.rl.eval_logs import EvaluationLog, RateLog
from spalp.rl.metrics import EvaluationResult, SuccessEvaluation
from spalp.rl.rollouts import evaluate_tasks, sac_predictor
from spalp.rl.test_sets import (
    BALL_CATCHING_TARGET_SEED,
    BALL_CATCHING_UNIFORM_SEED,
    STUMP_TRACKS_SEED,
    draw_test_set,
    load_test_set,
)

__all__ = [
    "BALL_CATCHING_TARGET_SEED",
    "BALL_CATCHING_UNIFORM_SEED",
    "STUMP_TRACKS_SEED",
    "EvaluationLog",
    "EvaluationResult",
    "RateLog",
    "SuccessEvaluation",
    "draw_test_set",
    "evaluate_tasks",
    "load_test_set",
    "sac_predictor",
]
