"""Evaluation results: "% mastered" of one test set, success (catch) rates over named test sets.

- :class:`EvaluationResult`: one episode per test task; a task is *mastered* when its return is
  above the profile's threshold (230 for the walker). Its headline is the percentage mastered.
- :class:`SuccessEvaluation`: results over several named test sets (ball catching: ``target``,
  ``uniform``); its headline is the success rate of each set, the percentage of episodes whose
  last step reports ``info["is_success"]``, named by the profile's rate (``catch rate``).

Both give ``scalars()`` (the logged values, ``eval/<key>`` in TensorBoard and the CSV columns),
``headline()`` (a progress bar's short text) and ``summary()`` (the line ``spalp evaluate`` and
``spalp train`` print). The text helpers :func:`mastery_text` and :func:`rate_text` also format
rows read back from an evaluation CSV (:mod:`spalp.rl.eval_logs`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "EvaluationResult",
    "SuccessEvaluation",
    "mastery_text",
    "rate_label",
    "rate_text",
    "return_text",
]


def mean_or_nan(values: np.ndarray) -> float:
    """Mean of ``values`` (``nan`` when empty)."""
    return float(np.mean(values)) if values.size else float("nan")


def rate_label(prefix: str) -> str:
    """The words of a rate column prefix: ``"catch_rate"`` -> ``"catch rate"``."""
    return prefix.replace("_", " ")


def mastery_text(percent: float, mean_return: float, counts: tuple[int, int] | None) -> str:
    """``"50.0% mastered (1/2 test tasks), mean return -80.1"`` (counts: mastered, tasks)."""
    of = "" if counts is None else f" ({counts[0]}/{counts[1]} test tasks)"
    return f"{percent:.1f}% mastered{of}, mean return {mean_return:.1f}"


def rate_text(
    label: str,
    name: str,
    rate: float,
    mean_return: float,
    counts: tuple[int, int] | None,
    return_name: str = "mean_return",
) -> str:
    """``"catch rate (target) 25.0% (1/4 episodes), mean return 3.2"`` (rate in percent;
    ``return_name`` in words: ``mean discounted return`` for discounted returns)."""
    of = "" if counts is None else f" ({counts[0]}/{counts[1]} episodes)"
    words = return_name.replace("_", " ")
    return f"{label} ({name}) {rate:.1f}%{of}, {words} {mean_return:.1f}"


def return_text(mean_return: float, n: int) -> str:
    """``"mean return 112.0 over 50 test tasks"`` (an evaluation without a threshold)."""
    return f"mean return {mean_return:.1f} over {n} test tasks"


@dataclass(frozen=True)
class EvaluationResult:
    """Outcome of one evaluation on one test set.

    ``returns`` float64 ``(n,)`` (undiscounted episode returns), ``mastered`` bool ``(n,)``
    (return above the threshold; all False without one), ``successes`` bool ``(n,)`` (the last
    step's ``info["is_success"]``) or ``None`` when the env does not report it.
    """

    returns: np.ndarray
    mastered: np.ndarray
    successes: np.ndarray | None = None
    #: False when no threshold was given: the mean return is then the result's metric.
    thresholded: bool = True

    @property
    def percent_mastered(self) -> float:
        """Percentage (0-100) of mastered tasks."""
        return 100.0 * float(self.mastered.mean()) if self.mastered.size else 0.0

    @property
    def success_rate(self) -> float:
        """Percentage (0-100) of successful episodes (``ValueError`` if none were reported)."""
        if self.successes is None:
            raise ValueError("this evaluation's env reported no info['is_success']")
        return 100.0 * float(self.successes.mean()) if self.successes.size else 0.0

    def scalars(self) -> dict[str, float]:
        """Logged values (TensorBoard ``eval/<key>``)."""
        if not self.thresholded:
            return {"mean_return": mean_or_nan(self.returns)}
        return {"percent_mastered": self.percent_mastered, "mean_return": mean_or_nan(self.returns)}

    def headline(self) -> str:
        """Short text for a progress bar (``mastered 50%``)."""
        if not self.thresholded:
            return f"mean return {mean_or_nan(self.returns):.1f}"
        return f"mastered {self.percent_mastered:.0f}%"

    def summary(self) -> str:
        """One line: ``50.0% mastered (1/2 test tasks), mean return -80.1``."""
        if not self.thresholded:
            return return_text(mean_or_nan(self.returns), int(self.returns.size))
        counts = (int(self.mastered.sum()), int(self.mastered.size))
        return mastery_text(self.percent_mastered, mean_or_nan(self.returns), counts)


@dataclass(frozen=True)
class SuccessEvaluation:
    """Success rates of one evaluation over named test sets (ball catching: target, uniform).

    ``results`` maps each test set's name to its :class:`EvaluationResult` (with ``successes``);
    ``prefix`` names the rate columns (``catch_rate`` -> ``catch_rate_target``, ...) and, in
    words, the rate in texts (``catch rate (target) 25.0%``); ``return_name`` the mean-return
    columns (``mean_return``, or ``mean_discounted_return`` for discounted returns). The first
    set is the main one.
    """

    results: dict[str, EvaluationResult]
    prefix: str = "success_rate"
    return_name: str = "mean_return"

    def __post_init__(self) -> None:
        if not self.results:
            raise ValueError("SuccessEvaluation needs at least one test set")
        for name, result in self.results.items():
            if result.successes is None:
                raise ValueError(f"test set {name!r}: the env reported no info['is_success']")

    @property
    def first(self) -> EvaluationResult:
        """The result of the first (main) test set."""
        return next(iter(self.results.values()))

    @property
    def success_rate(self) -> float:
        """Success rate (percent, 0-100) of the first (main) set; ball catching: the catch rate."""
        return self.first.success_rate

    @property
    def label(self) -> str:
        """The rate in words (``"catch rate"``)."""
        return rate_label(self.prefix)

    def rates(self) -> dict[str, float]:
        """``{f"{prefix}_{name}": success rate in percent}`` in test-set order."""
        return {f"{self.prefix}_{k}": r.success_rate for k, r in self.results.items()}

    def scalars(self) -> dict[str, float]:
        """Logged values: the rates, then ``<return_name>_<name>``."""
        means = {f"{self.return_name}_{k}": mean_or_nan(r.returns) for k, r in self.results.items()}
        return {**self.rates(), **means}

    def headline(self) -> str:
        """Short text for a progress bar (``catch rate (target) 12%, (uniform) 30%``)."""
        rates = ", ".join(f"({k}) {r.success_rate:.0f}%" for k, r in self.results.items())
        return f"{self.label} {rates}"

    def summary(self) -> str:
        """One line per set, joined by ``"; "``: rate, successes / episodes, mean return."""
        return "; ".join(
            rate_text(self.label, k, r.success_rate, mean_or_nan(r.returns), _successes(r),
                      self.return_name)
            for k, r in self.results.items()
        )  # fmt: skip


def _successes(result: EvaluationResult) -> tuple[int, int]:
    assert result.successes is not None  # checked by SuccessEvaluation
    return int(result.successes.sum()), int(result.successes.size)
