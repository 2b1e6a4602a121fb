"""Reading run directories of every kind: a toy or sweep run, or a ``spalp train`` directory.

:func:`read_run` returns a :class:`RunRecord`, the one view of a run that ``spalp results`` and
the plots use, whatever wrote it:

- a **sweep run** (``spalp toy``, ``spalp sweep``, ``spalp reproduce``): ``config.json`` holds its
  spec (kind, env and teacher options, seed, labels, length); an RL sweep run trains in its
  ``train/`` subdirectory;
- a **training run** (``spalp train``): ``run.json`` holds its settings.

:func:`find_runs` lists the run directories below a folder.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spalp.records.files import (
    CURVE,
    EVALUATION,
    FAILED,
    FITS,
    MIXTURES,
    SETTINGS,
    SPEC,
    SUMMARY,
    TEST_SET,
    check_format,
    read_csv,
    read_json,
)
from spalp.records.fits import Mixtures, read_fits, read_mixtures
from spalp.records.labels import teacher_label

__all__ = [
    "TRAIN_SUBDIR",
    "RunRecord",
    "evaluation_metrics",
    "find_runs",
    "headline_column",
    "is_run_dir",
    "read_run",
]

#: Where an RL sweep run trains, inside its run directory.
TRAIN_SUBDIR = "train"


@dataclass
class RunRecord:
    """One run directory, read.

    Attributes
    ----------
    path: the run directory.
    source: ``"sweep"`` (a ``config.json`` spec) or ``"train"`` (a ``spalp train`` ``run.json``).
    kind: the run kind (``"toy"``, ``"stump-tracks"``, ``"ball-catching"``, ...).
    env, teacher: the labels tables and plots show.
    teacher_name: the teacher's registry name.
    seed: the run's seed.
    length: episodes (toy) or env steps (RL) asked for.
    spec: the parsed ``config.json`` / ``run.json``.
    summary: the parsed ``summary.json``, or ``None`` while the run is unfinished.
    format_version: the records format of the directory (0: written before ``format.json``).
    failed, error: whether the last attempt raised (``failed.json``, no summary), and its error.
    """

    path: Path
    source: str
    kind: str
    env: str
    teacher: str
    teacher_name: str
    seed: int
    length: int
    spec: dict[str, Any]
    summary: dict[str, Any] | None = None
    format_version: int = 0
    failed: bool = False
    error: str = ""
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def title(self) -> str:
        """``"<env> | <teacher> | seed <k>"``."""
        return f"{self.env} | {self.teacher} | seed {self.seed}"

    @property
    def data_dir(self) -> Path:
        """Where the run's curve / evaluation and fit files are (``train/`` of an RL sweep run)."""
        sub = self.path / TRAIN_SUBDIR
        return sub if self.source == "sweep" and (sub / SETTINGS).is_file() else self.path

    def curve(self) -> tuple[np.ndarray, np.ndarray, str]:
        """``(x, percent, x_name)``: the toy's % mastered over episodes, or an RL run's headline
        evaluation metric (% mastered, or the target catch rate) over env steps."""
        d = self.data_dir
        if (d / CURVE).is_file():
            cols = read_csv(d / CURVE, ("episode", "mastered"))
            return cols["episode"], cols["mastered"], "episodes"
        cols = self.evaluation()
        metric = headline_column(cols)
        if metric is None:
            return np.zeros(0), np.zeros(0), "environment steps"
        return cols["step"], cols[metric], "environment steps"

    def evaluation(self) -> dict[str, np.ndarray]:
        """``evaluation.csv``'s columns (empty without the file)."""
        path = self.data_dir / EVALUATION
        return read_csv(path, ("step",)) if path.is_file() else {}

    def fits(self) -> dict[str, np.ndarray] | None:
        """``fits.csv``'s columns, or ``None`` for a run without a fit log (random teacher)."""
        return read_fits(self.data_dir) if (self.data_dir / FITS).is_file() else None

    def test_set(self) -> dict[str, Any] | None:
        """``test_set.json`` (an RL run's test tasks, names, threshold), or ``None`` without it."""
        path = self.data_dir / TEST_SET
        if not path.is_file():
            return None
        data = read_json(path)
        if not isinstance(data, dict) or not isinstance(data.get("sets"), dict):
            raise ValueError(f"{path} is not a test-set record (needs a 'sets' table)")
        return data

    def mixtures(self) -> Mixtures | None:
        """``mixtures.npz``, or ``None`` without it."""
        return read_mixtures(self.data_dir) if (self.data_dir / MIXTURES).is_file() else None


def headline_column(evaluation: dict[str, np.ndarray]) -> str | None:
    """The evaluation column a curve shows: ``percent_mastered``, else the first catch rate, else
    ``mean_return``."""
    if "percent_mastered" in evaluation:
        return "percent_mastered"
    rates = [c for c in evaluation if "_rate_" in c]
    if rates:
        return rates[0]
    return "mean_return" if "mean_return" in evaluation else None  # a gym env, no threshold


def evaluation_metrics(run_dir: str | os.PathLike[str]) -> dict[str, float | int]:
    """The summary metrics of a training run, from its ``evaluation.csv``.

    Stump Tracks (``step, percent_mastered, return_00, ...``): ``final_mastered`` /
    ``best_mastered`` (% of the test set mastered at the last / best evaluation, 0..100) and
    ``final_mean_return`` (mean test return at the last evaluation). Ball catching (``step,
    catch_rate_target, catch_rate_uniform, mean_return_target, mean_return_uniform``):
    ``final_<column>`` for each column and ``best_<column>`` for the rates (percent). Both:
    ``final_step`` (env steps at the last evaluation) and ``n_evaluations``. Raises
    ``ValueError`` when there is no evaluation row.
    """
    path = Path(run_dir) / EVALUATION
    if not path.is_file():
        raise ValueError(f"the training wrote no {path}; cannot summarise the run")
    cols = read_csv(path, ("step",))
    if not cols["step"].size:
        raise ValueError(f"{path} holds no evaluation row")
    returns = [c for c in cols if c.startswith("return_") and c[7:].isdigit()]
    out: dict[str, float | int] = {}
    for col in (c for c in cols if c != "step" and c not in returns):
        name = "mastered" if col == "percent_mastered" else col
        out[f"final_{name}"] = float(cols[col][-1])
        if col == "percent_mastered" or "rate" in col:
            out[f"best_{name}"] = float(cols[col].max())
    if returns:
        last = [float(cols[c][-1]) for c in returns]
        out["final_mean_return"] = float(sum(last) / len(last))
    out["final_step"] = int(cols["step"][-1])
    out["n_evaluations"] = int(cols["step"].size)
    return out


def is_run_dir(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` holds a run: a sweep run's ``config.json`` or a training's ``run.json``."""
    p = Path(path)
    return (p / SPEC).is_file() or (p / SETTINGS).is_file()


def find_runs(root: str | os.PathLike[str]) -> list[Path]:
    """Run directories at any depth below ``root`` (itself included), sorted; the ``train/``
    directory of an RL sweep run is part of that run, not a run of its own."""
    root = Path(root)
    found = {p.parent for name in (SPEC, SETTINGS) for p in root.rglob(name) if p.is_file()}
    inner = {p for p in found if p.name == TRAIN_SUBDIR and (p.parent / SPEC).is_file()}
    return sorted(found - inner)


def read_run(path: str | os.PathLike[str]) -> RunRecord:
    """Read the run in ``path``; ``ValueError`` naming the file when it cannot be read."""
    p = Path(path)
    version = check_format(p)
    if (p / SPEC).is_file():
        record = _from_spec(p, _object(p / SPEC))
    elif (p / SETTINGS).is_file():
        record = _from_settings(p, _object(p / SETTINGS))
    else:
        raise ValueError(f"{p} is not a run directory: it has neither {SPEC} nor {SETTINGS}")
    record.format_version = version
    if (p / SUMMARY).is_file():
        record.summary = _object(p / SUMMARY)
    record.failed = record.summary is None and (p / FAILED).is_file()
    if record.failed:
        record.error = _failure(p / FAILED)
    return record


def _failure(path: Path) -> str:
    """The error message of a ``failed.json`` (or what is wrong with the file)."""
    try:
        data = read_json(path)
    except ValueError:
        return f"unreadable {path}"
    return str(data.get("error", "")) if isinstance(data, dict) else f"malformed {path}"


def _object(path: Path) -> dict[str, Any]:
    data = read_json(path)
    if not isinstance(data, dict):
        raise ValueError(f"{path} must hold a JSON object, got {type(data).__name__}")
    return data


def _from_spec(path: Path, spec: dict[str, Any]) -> RunRecord:
    missing = [k for k in ("kind", "teacher", "seed") if k not in spec]
    if missing or not isinstance(spec["teacher"], dict):
        raise ValueError(f"{path / SPEC} is not a run spec (needs kind, teacher and seed)")
    labels, teacher = spec.get("labels") or {}, spec["teacher"]
    name = str(teacher.get("name", ""))
    return RunRecord(
        path=path, source="sweep", kind=str(spec["kind"]),
        env=str(labels.get("env") or spec["kind"]),
        teacher=str(labels.get("teacher") or teacher_label(name, teacher.get("options") or {})),
        teacher_name=name, seed=_int(spec["seed"], path / SPEC, "seed"),
        length=_int(spec.get("episodes", 0), path / SPEC, "episodes"), spec=spec,
        options={**{f"env.{k}": v for k, v in (spec.get("env") or {}).items()},
                 **{f"teacher.{k}": v for k, v in (teacher.get("options") or {}).items()}},
    )  # fmt: skip


def _from_settings(path: Path, info: dict[str, Any]) -> RunRecord:
    name = str(info.get("teacher", ""))
    options = info.get("teacher_options") or {}
    return RunRecord(
        path=path, source="train", kind=str(info.get("env", "")), env=str(info.get("env", "")),
        teacher=teacher_label(name, options), teacher_name=name,
        seed=_int(info.get("seed", -1), path / SETTINGS, "seed"),
        length=_int(info.get("steps", 0), path / SETTINGS, "steps"), spec=info,
        options={f"teacher.{k}": v for k, v in options.items()},
    )  # fmt: skip


def _int(value: Any, path: Path, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{path}: {key} must be an integer, got {value!r}")
    return value
