"""A run's evaluation: its profile's metric on its test sets, and the CSV log of the results.

``"mastery"`` (the walker): an :class:`~spalp.rl.metrics.EvaluationResult` on the profile's test
set, logged by an :class:`~spalp.rl.eval_logs.EvaluationLog`. ``"success"`` (ball catching): a
:class:`~spalp.rl.metrics.SuccessEvaluation` over the profile's named test sets, logged by a
:class:`~spalp.rl.eval_logs.RateLog`. Stochastic evaluations draw their action noise from
``numpy.random.default_rng([evaluation] seed)``, fresh at every evaluation, one stream over all
sets in order.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from spalp.records import TEST_SET, write_json
from spalp.rl.environment import env_kwargs, make_env
from spalp.rl.eval_logs import EvaluationLog, RateLog
from spalp.rl.metrics import EvaluationResult, SuccessEvaluation
from spalp.rl.profiles import TrainingProfile
from spalp.rl.rollouts import Predict, evaluate_tasks
from spalp.rl.students import predictor
from spalp.rl.test_sets import first_tasks

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = ["Evaluator"]

#: Episodes run side by side on each metric's test sets.
_BATCH = {"mastery": 50, "success": 100}


def _mastery_set(profile: TrainingProfile, ev: dict[str, Any]) -> str:
    """The test set file of the ``"mastery"`` metric: the profile's, or the one named."""
    name = ev.get("test_set")
    if name is None:
        return profile.test_set
    if name not in profile.test_sets:
        known = ", ".join(profile.test_sets) or "none"
        raise ValueError(
            f"[evaluation] test_set = {name!r} is not a test set of {profile.name}; "
            f"named test sets: {known}"
        )
    return profile.test_sets[name]


def _mastery_tasks(profile: TrainingProfile, ev: dict[str, Any], n: int | None) -> np.ndarray:
    """The ``"mastery"`` metric's tasks: the profile's own ``test_tasks``, or a test set file's."""
    if profile.test_tasks is None:
        return first_tasks(_mastery_set(profile, ev), n, profile.name)
    tasks = np.array(profile.test_tasks, dtype=np.float64)
    if n is not None and n > len(tasks):
        raise ValueError(
            f"[evaluation] n_tasks = {n} but the {profile.name} test set has {len(tasks)} tasks"
        )
    return tasks if n is None else tasks[:n]


class Evaluator:
    """``evaluator(model)`` evaluates an SB3 model (SAC or PPO); ``log(path)`` opens its CSV.

    Parameters
    ----------
    profile:
        The training profile (metric, test sets, threshold, deterministic or sampled actions).
    cfg:
        The resolved training config (its ``[evaluation]`` and ``[env]`` sections are used).
    progress:
        Show each test set's finished episodes (``evaluating target: 12/200 tasks``).
    """

    def __init__(self, profile: TrainingProfile, cfg: dict[str, Any], *, progress: bool = False):
        ev = cfg["evaluation"]
        self.profile, self.progress = profile, progress
        self.env_kwargs = env_kwargs(cfg, profile, evaluation=True)
        self.seed: int = ev["seed"]
        det = ev["deterministic"]
        self.deterministic: bool = profile.deterministic_eval if det is None else det
        n = ev["n_tasks"]
        if profile.metric == "mastery":
            self.sets = {"test": _mastery_tasks(profile, ev, n)}
            threshold = ev["threshold"]
            self.threshold = profile.mastery_threshold if threshold is None else float(threshold)
        else:
            if ev.get("test_set") is not None:
                raise ValueError(
                    f"[evaluation] test_set applies to the mastery metric; {profile.name} "
                    f"evaluates on all of its test sets ({', '.join(profile.test_sets)})"
                )
            self.sets = {
                key: first_tasks(name, n, profile.name) for key, name in profile.test_sets.items()
            }
            self.threshold = None

    def write_record(self, run_dir: Path) -> Path:
        """``run_dir/test_set.json``: the tasks this evaluator runs, for readers of the run."""
        return write_json(run_dir / TEST_SET, {
            "metric": self.profile.metric, "names": list(self.profile.task_space.names),
            "threshold": self.threshold,
            "sets": {name: tasks.tolist() for name, tasks in self.sets.items()},
        })  # fmt: skip

    def predictor(self, model: BaseAlgorithm) -> Predict:
        """The policy of ``model`` as ``predict(obs) -> actions`` (fresh noise generator)."""
        rng = None if self.deterministic else np.random.default_rng(self.seed)
        return predictor(model, deterministic=self.deterministic, rng=rng)

    def run_set(self, predict: Predict, name: str) -> EvaluationResult:
        """One episode per task of test set ``name``."""
        desc = "evaluating" if self.profile.metric == "mastery" else f"evaluating {name}"
        result = evaluate_tasks(
            predict,
            lambda: make_env(self.profile, self.env_kwargs),
            self.sets[name],
            threshold=self.threshold,
            seed=self.seed,
            batch=_BATCH[self.profile.metric],
            progress=self.progress,
            desc=desc,
            discount=self.profile.return_discount,
        )
        if self.profile.metric == "mastery" and self.threshold is None:
            return replace(result, thresholded=False)  # the mean return is the metric
        return result

    def __call__(self, model: BaseAlgorithm) -> EvaluationResult | SuccessEvaluation:
        """Evaluate ``model`` on every test set."""
        predict = self.predictor(model)  # one noise stream over all sets, in order
        if self.profile.metric == "mastery":
            return self.run_set(predict, "test")
        results = {name: self.run_set(predict, name) for name in self.sets}
        return SuccessEvaluation(
            results, prefix=self.profile.rate_name, return_name=self.profile.return_name
        )

    def log(self, path: str | os.PathLike[str]) -> EvaluationLog | RateLog:
        """The CSV log of this evaluation's results at ``path``."""
        if self.profile.metric == "mastery":
            return EvaluationLog(path, len(self.sets["test"]), mastery=self.threshold is not None)
        return RateLog(
            path, list(self.sets), prefix=self.profile.rate_name,
            return_name=self.profile.return_name,
        )  # fmt: skip
