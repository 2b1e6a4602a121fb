"""Fixed test sets and the "% mastered" evaluation.

The Stump Tracks test set (``spalp/data/stump_tracks_test_set.json``) holds 50 tasks drawn
uniformly over ``[0, 3] x [0, 6]`` by :func:`draw_test_set` with seed :data:`STUMP_TRACKS_SEED`
(``numpy.random.default_rng(seed).random((50, 2))`` mapped to the box, height first then spacing
in each row); ``scripts/make_test_set.py`` regenerates it. A test task is *mastered* when one
deterministic episode returns more than the threshold (230 for the walker).

Results go to a CSV file (:class:`EvaluationLog`): one row per evaluation with the training step,
the percentage of mastered tasks and each task's return (columns ``return_00``, ``return_01``, ...
in test-set order). The file is rewritten through a temporary file and ``os.replace`` so a killed
run never leaves a half-written row.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from spalp.tasks import TaskSpace

__all__ = [
    "STUMP_TRACKS_SEED",
    "EvaluationLog",
    "EvaluationResult",
    "draw_test_set",
    "evaluate_tasks",
    "load_test_set",
]

#: Seed of the Stump Tracks test set.
STUMP_TRACKS_SEED = 20_190_000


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
    """Returns of one evaluation: ``returns`` float64 ``(n,)``, ``mastered`` bool ``(n,)``."""

    returns: np.ndarray
    mastered: np.ndarray

    @property
    def percent_mastered(self) -> float:
        """Percentage (0-100) of mastered tasks."""
        return 100.0 * float(self.mastered.mean()) if self.mastered.size else 0.0


def evaluate_tasks(
    predict: Callable[[np.ndarray], np.ndarray],
    make_env: Callable[[], Any],
    tasks: np.ndarray,
    *,
    threshold: float,
    seed: int = 0,
    batch: int = 50,
) -> EvaluationResult:
    """Run one episode per task with actions ``predict(obs)``; returns and mastery flags.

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
        A task is mastered when its return is strictly above it.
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
                    o, reward, terminated, truncated, _ = envs[j].step(action)
                    returns[idx[j]] += float(reward)
                    obs[j] = o
                    if not (terminated or truncated):
                        still.append(j)
                active = still
    finally:
        for env in envs:
            env.close()
    return EvaluationResult(returns=returns, mastered=returns > threshold)


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class EvaluationLog:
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

    def rows(self) -> list[dict[str, float]]:
        """All rows, as ``{column: value}`` (``step`` an int)."""
        if not self.path.exists():
            return []
        with self.path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames != self.columns:
                raise ValueError(
                    f"{self.path} has columns {reader.fieldnames}, expected {len(self.columns)} "
                    f"columns for {self.n_tasks} test tasks"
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
        _atomic_write(self.path, buf.getvalue())

    def append(self, step: int, result: EvaluationResult) -> None:
        """Add the row of ``result`` at training step ``step`` (rewrites the file atomically)."""
        if result.returns.shape != (self.n_tasks,):
            raise ValueError(
                f"evaluation has {result.returns.shape} returns, the log expects {self.n_tasks}"
            )
        row: dict[str, float] = {"step": int(step), "percent_mastered": result.percent_mastered}
        row.update({f"return_{i:02d}": float(r) for i, r in enumerate(result.returns)})
        self._write([*self.rows(), row])

    def truncate_after(self, step: int) -> int:
        """Drop rows with a step beyond ``step`` (a resumed run redoes them); returns how many."""
        rows = self.rows()
        kept = [r for r in rows if r["step"] <= step]
        if len(kept) != len(rows):
            self._write(kept)
        return len(rows) - len(kept)
