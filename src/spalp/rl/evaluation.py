"""Fixed test sets and the two evaluation metrics: "% mastered" and success (catch) rates.

The Stump Tracks test set (``spalp/data/stump_tracks_test_set.json``) holds 50 tasks drawn
uniformly over ``[0, 3] x [0, 6]`` by :func:`draw_test_set` with seed :data:`STUMP_TRACKS_SEED`
(``numpy.random.default_rng(seed).random((50, 2))`` mapped to the box, height first then spacing
in each row); ``scripts/make_test_set.py`` regenerates it. A test task is *mastered* when one
deterministic episode returns more than the threshold (230 for the walker).

Results go to a CSV file (:class:`EvaluationLog`): one row per evaluation with the training step,
the percentage of mastered tasks and each task's return (columns ``return_00``, ``return_01``, ...
in test-set order). The file is rewritten through a temporary file and ``os.replace`` so a killed
run never leaves a half-written row.

Ball catching uses the *success* metric instead (:class:`SuccessEvaluation`, :class:`RateLog`): the
percentage of test episodes whose last step reports ``info["is_success"]``, over each of several
named test sets. Its two sets hold 200 contexts each:

- ``ball_catching_target_test_set.json``: drawn from the target distribution mu(c) by
  ``spalp.envs.ball_catching.sample_target_context(numpy.random.default_rng(seed), 200)`` with
  seed :data:`BALL_CATCHING_TARGET_SEED` (clipped Gaussian, rows ``(phi, r, d)``);
- ``ball_catching_uniform_test_set.json``: uniform over the context box (the SPALP paper's
  "random tasks"), ``draw_test_set(TASK_SPACE, 200, BALL_CATCHING_UNIFORM_SEED)``.

Its CSV has the columns ``step, catch_rate_target, catch_rate_uniform, mean_return_target,
mean_return_uniform`` (rates in percent, 0-100). As in the original, the catch rate is measured
with the *stochastic* policy (actions sampled from the squashed Gaussian, with a
``numpy.random.Generator`` seeded by the ``[evaluation] seed``: see :func:`sac_predictor`); the
``[evaluation] deterministic = true`` option uses the mean action instead.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from spalp._atomic import atomic_write_text
from spalp.tasks import TaskSpace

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

#: Seed of the Stump Tracks test set.
STUMP_TRACKS_SEED = 20_190_000
#: Seeds of the ball-catching test sets (200 contexts from mu(c); 200 uniform contexts).
BALL_CATCHING_TARGET_SEED = 20_200_001
BALL_CATCHING_UNIFORM_SEED = 20_200_002


def draw_test_set(space: TaskSpace, n: int, seed: int) -> np.ndarray:
    """``n`` tasks drawn uniformly in ``space``: float64 ``(n, d)``, columns in space order."""
    return space.sample_uniform(np.random.default_rng(seed), size=n)


def load_test_set(name: str) -> tuple[np.ndarray, dict[str, Any]]:
    """Read a test set file of ``spalp/data`` (e.g. ``"stump_tracks_test_set.json"``).

    Returns the tasks (float64 ``(n, d)``, task units) and the file's metadata (seed, task space).
    """
    try:
        text = resources.files("spalp").joinpath("data", name).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"no test set {name!r} in spalp/data") from None
    data = json.loads(text)
    tasks = np.asarray(data["tasks"], dtype=np.float64)
    space = TaskSpace.from_dict(data["task_space"])
    for i, task in enumerate(tasks):
        space.check(task, what=f"test task {i} of {name}")
    return tasks, data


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
        return {"percent_mastered": self.percent_mastered, "mean_return": _mean(self.returns)}

    def headline(self) -> str:
        """Short text for a progress bar."""
        return f"mastered {self.percent_mastered:.0f}%"


def _mean(values: np.ndarray) -> float:
    return float(np.mean(values)) if values.size else float("nan")


@dataclass(frozen=True)
class SuccessEvaluation:
    """Success rates of one evaluation over named test sets (ball catching: target, uniform).

    ``results`` maps each test set's name to its :class:`EvaluationResult` (with ``successes``);
    ``prefix`` names the rate columns (``catch_rate`` -> ``catch_rate_target``, ...). The
    properties ``returns``, ``mastered`` and ``percent_mastered`` are those of the *first* set,
    with "mastered" meaning "successful", so code written for the mastery metric (``spalp
    evaluate``'s summary line) reports the first set's success rate.
    """

    results: dict[str, EvaluationResult]
    prefix: str = "success_rate"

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
    def returns(self) -> np.ndarray:
        """Returns of the first test set."""
        return self.first.returns

    @property
    def mastered(self) -> np.ndarray:
        """Successes of the first test set."""
        assert self.first.successes is not None
        return self.first.successes

    @property
    def percent_mastered(self) -> float:
        """Success rate (percent) of the first test set."""
        return self.first.success_rate

    def rates(self) -> dict[str, float]:
        """``{f"{prefix}_{name}": success rate in percent}`` in test-set order."""
        return {f"{self.prefix}_{k}": r.success_rate for k, r in self.results.items()}

    def scalars(self) -> dict[str, float]:
        """Logged values: the rates, then ``mean_return_<name>``."""
        means = {f"mean_return_{k}": _mean(r.returns) for k, r in self.results.items()}
        return {**self.rates(), **means}

    def headline(self) -> str:
        """Short text for a progress bar (``target 12% uniform 30%``)."""
        return " ".join(f"{k} {r.success_rate:.0f}%" for k, r in self.results.items())


def sac_predictor(
    model: Any, *, deterministic: bool, rng: np.random.Generator | None = None
) -> Callable[[np.ndarray], np.ndarray]:
    """``predict(obs) -> actions`` of an SB3 SAC model, for :func:`evaluate_tasks`.

    Deterministic: ``model.predict(obs, deterministic=True)`` (the squashed mean action).
    Stochastic: samples ``tanh(mean + std * eps)`` with ``eps ~ N(0, 1)`` drawn from ``rng`` (not
    from torch's global generator, so evaluating neither depends on nor disturbs the training's
    randomness), then rescales to the action space as SB3 does. Actions: ``(k, *action_shape)``.
    """
    if deterministic:
        return lambda obs: model.predict(obs, deterministic=True)[0]
    if rng is None:
        raise ValueError("the stochastic SAC predictor needs a numpy.random.Generator rng")
    import torch

    policy = model.policy

    def predict(obs: np.ndarray) -> np.ndarray:
        obs_t, _ = policy.obs_to_tensor(obs)
        with torch.no_grad():
            mean, log_std, _ = policy.actor.get_action_dist_params(obs_t)
        mean, std = mean.cpu().numpy(), np.exp(log_std.cpu().numpy())
        squashed = np.tanh(mean + std * rng.standard_normal(mean.shape))
        action = policy.unscale_action(squashed.astype(np.float32))
        return np.clip(action, model.action_space.low, model.action_space.high)

    return predict


def evaluate_tasks(
    predict: Callable[[np.ndarray], np.ndarray],
    make_env: Callable[[], Any],
    tasks: np.ndarray,
    *,
    threshold: float | None = None,
    seed: int = 0,
    batch: int = 50,
) -> EvaluationResult:
    """Run one episode per task with actions ``predict(obs)``; returns, mastery and success flags.

    Parameters
    ----------
    predict:
        Maps a batch of observations ``(k, *obs_shape)`` to actions ``(k, *action_shape)``
        (``lambda obs: model.predict(obs, deterministic=True)[0]`` for an SB3 model).
    make_env:
        Gives a task-settable env; ``min(batch, len(tasks))`` of them are made and reused.
    tasks:
        Test tasks, float64 ``(n, d)`` in task units.
    threshold:
        A task is mastered when its return is strictly above it (``None``: no task is).
    seed:
        Episode ``i`` is reset with ``seed + i`` and ``options={"task": tasks[i]}``.
    batch:
        Episodes run side by side, stepped in lockstep with one ``predict`` call per step (a
        single policy forward pass for the whole batch instead of one per env step).
    """
    from spalp.rl.wrappers import check_task_echo

    tasks = np.asarray(tasks, dtype=np.float64)
    if isinstance(batch, bool) or int(batch) != batch or batch < 1:
        raise ValueError(f"batch must be a positive integer, got {batch!r}")
    returns = np.zeros(len(tasks))
    successes = np.zeros(len(tasks), dtype=bool)
    reported = False  # did the env ever put is_success in a terminal info?
    envs = [make_env() for _ in range(min(int(batch), len(tasks)))]
    try:
        for first in range(0, len(tasks), len(envs)):
            idx = list(range(first, min(first + len(envs), len(tasks))))
            obs = []
            for env, i in zip(envs, idx, strict=False):
                o, info = env.reset(seed=seed + i, options={"task": tasks[i]})
                check_task_echo(info, tasks[i], where="evaluation reset")
                obs.append(o)
            active = list(range(len(idx)))  # positions in idx still running
            while active:
                actions = predict(np.stack([obs[j] for j in active]))
                still = []
                for action, j in zip(actions, active, strict=True):
                    o, reward, terminated, truncated, info = envs[j].step(action)
                    returns[idx[j]] += float(reward)
                    obs[j] = o
                    if not (terminated or truncated):
                        still.append(j)
                    elif "is_success" in info:
                        reported = True
                        successes[idx[j]] = bool(info["is_success"])
                active = still
    finally:
        for env in envs:
            env.close()
    mastered = returns > threshold if threshold is not None else np.zeros(len(tasks), bool)
    return EvaluationResult(
        returns=returns, mastered=mastered, successes=successes if reported else None
    )


class _CsvLog:
    """A CSV of evaluation rows with fixed ``columns`` (``step`` first), rewritten atomically."""

    columns: list[str]
    path: Path

    def _layout(self) -> str:
        return f"{len(self.columns)} columns"

    def rows(self) -> list[dict[str, float]]:
        """All rows, as ``{column: value}`` (``step`` an int)."""
        if not self.path.exists():
            return []
        with self.path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames != self.columns:
                raise ValueError(
                    f"{self.path} has columns {reader.fieldnames}, expected {self._layout()}"
                )
            out: list[dict[str, float]] = []
            for row in reader:
                parsed: dict[str, float] = {k: float(v) for k, v in row.items()}
                parsed["step"] = int(parsed["step"])
                out.append(parsed)
        return out

    def _write(self, rows: list[dict[str, float]]) -> None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.columns, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
        atomic_write_text(self.path, buf.getvalue())

    def truncate_after(self, step: int) -> int:
        """Drop rows with a step beyond ``step`` (a resumed run redoes them); returns how many."""
        rows = self.rows()
        kept = [r for r in rows if r["step"] <= step]
        if len(kept) != len(rows):
            self._write(kept)
        return len(rows) - len(kept)


class EvaluationLog(_CsvLog):
    """The evaluation CSV: ``step, percent_mastered, return_00, ..., return_{n-1}``.

    Parameters
    ----------
    path:
        The CSV file (created on the first :meth:`append`).
    n_tasks:
        Number of test tasks (return columns); an existing file with another count is an error.
    """

    def __init__(self, path: str | os.PathLike[str], n_tasks: int):
        self.path = Path(path)
        self.n_tasks = int(n_tasks)
        self.columns = ["step", "percent_mastered"] + [f"return_{i:02d}" for i in range(n_tasks)]
        if self.path.exists():
            self.rows()  # fail early on a file of another layout

    def _layout(self) -> str:
        return f"{len(self.columns)} columns for {self.n_tasks} test tasks"

    def append(self, step: int, result: EvaluationResult) -> None:
        """Add the row of ``result`` at training step ``step`` (rewrites the file atomically)."""
        if result.returns.shape != (self.n_tasks,):
            raise ValueError(
                f"evaluation has {result.returns.shape} returns, the log expects {self.n_tasks}"
            )
        row: dict[str, float] = {"step": int(step), "percent_mastered": result.percent_mastered}
        row.update({f"return_{i:02d}": float(r) for i, r in enumerate(result.returns)})
        self._write([*self.rows(), row])


class RateLog(_CsvLog):
    """The success-metric CSV: ``step, <prefix>_<set>..., mean_return_<set>...``.

    For ball catching: ``step, catch_rate_target, catch_rate_uniform, mean_return_target,
    mean_return_uniform`` (rates in percent, 0-100; returns undiscounted).

    Parameters
    ----------
    path:
        The CSV file (created on the first :meth:`append`).
    sets:
        Names of the test sets, in column order.
    prefix:
        Name of the rate columns.
    """

    def __init__(
        self, path: str | os.PathLike[str], sets: list[str], prefix: str = "success_rate"
    ):
        if not sets:
            raise ValueError("RateLog needs at least one test set name")
        self.path = Path(path)
        self.sets, self.prefix = list(sets), prefix
        self.columns = (
            ["step"] + [f"{prefix}_{k}" for k in sets] + [f"mean_return_{k}" for k in sets]
        )
        if self.path.exists():
            self.rows()  # fail early on a file of another layout

    def _layout(self) -> str:
        return f"{self.columns} (test sets {', '.join(self.sets)})"

    def append(self, step: int, result: SuccessEvaluation) -> None:
        """Add the row of ``result`` at training step ``step`` (rewrites the file atomically)."""
        if list(result.results) != self.sets or result.prefix != self.prefix:
            raise ValueError(
                f"evaluation has test sets {list(result.results)} (prefix {result.prefix!r}), "
                f"the log expects {self.sets} (prefix {self.prefix!r})"
            )
        row: dict[str, float] = {"step": int(step), **result.scalars()}
        self._write([*self.rows(), row])
