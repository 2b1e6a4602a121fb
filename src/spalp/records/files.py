"""The names of every run file, and the one way each kind of file is written and read.

Every run directory, whatever wrote it (a toy run, a sweep run of any kind, ``spalp train``),
holds files from this list; no other module spells a run file's name:

============================  ===============================================================
``format.json``               the records format version (:data:`FORMAT_VERSION`), first
``config.json``               the run's spec (a sweep or toy run: a ``RunSpec``)
``run.json``                  the settings of a ``spalp train`` run
``summary.json``              final metrics; written last: a run is complete when it exists
``failed.json``               error and traceback of a run that raised
``curve.csv``                 the toy's % mastered curve: ``episode, mastered``
``evaluation.csv``            RL test-set evaluations, one row per evaluation: ``step, ...``
``reevaluation.csv``          rows of ``spalp evaluate``
``training.csv``              a ``jax-ppo`` run's PPO iterations: ``step, n_episodes, ...``
``test_set.json``             an RL run's test tasks: ``{"metric", "names", "threshold",
                              "sets": {name: [[task], ...]}}`` (task units)
``fits.csv``                  one row per teacher fit (:mod:`spalp.records.fits`)
``mixtures.npz``              each fit's mixture and fit window (:mod:`spalp.records.fits`)
``teacher_state.npz``         the final teacher (``Teacher.load`` reads it)
``sweep.json``                a sweep directory's list of run specs (beside ``runs/``)
``table.md``                  a sweep directory's results table (``spalp toy`` / ``sweep``)
``checkpoints/``              ``model_<step>.zip``, ``teacher_<step>.npz``, ``state_<step>.json``,
                              ``replay_buffer_<step>.pkl``, ``vecnormalize_<step>.pkl``,
                              ``student_<step>.npz``, ``envs_<step>.npz`` (on-policy
                              students), ``latest.json``
============================  ===============================================================

One JSON convention: UTF-8, two-space indent, sorted keys, a final newline, non-finite floats
written as the strings ``"inf"``, ``"-inf"``, ``"nan"`` (JSON has no such numbers; ``float()``
reads them back). CSV files have a header row and ``\\n`` line ends. Every write is atomic
(:mod:`spalp._atomic`: a reader sees the old file or the new one) and respects the umask.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spalp._atomic import atomic_write_bytes, atomic_write_text

__all__ = [
    "CHECKPOINTS",
    "CURVE",
    "EVALUATION",
    "FAILED",
    "FITS",
    "FORMAT",
    "FORMAT_VERSION",
    "LATEST",
    "MIXTURES",
    "REEVALUATION",
    "SETTINGS",
    "SPEC",
    "SUMMARY",
    "SWEEP",
    "TABLE",
    "TEACHER_STATE",
    "TEST_SET",
    "TRAINING",
    "RecordsFormatError",
    "check_format",
    "checkpoint_file",
    "checkpoint_steps",
    "read_csv",
    "read_json",
    "write_csv",
    "write_format",
    "write_json",
    "write_npz",
]

FORMAT = "format.json"
SWEEP = "sweep.json"
TABLE = "table.md"
SPEC = "config.json"
SETTINGS = "run.json"
SUMMARY = "summary.json"
FAILED = "failed.json"
CURVE = "curve.csv"
EVALUATION = "evaluation.csv"
REEVALUATION = "reevaluation.csv"
TEST_SET = "test_set.json"
TRAINING = "training.csv"
FITS = "fits.csv"
MIXTURES = "mixtures.npz"
TEACHER_STATE = "teacher_state.npz"
CHECKPOINTS = "checkpoints"
LATEST = "latest.json"

#: Version of the run-directory layout this spalp writes. 1: every run kind has the same fit log,
#: mixtures, summary and ``format.json``. A directory without ``format.json`` is version 0 (the
#: layout before, which this version still reads).
FORMAT_VERSION = 1

#: Checkpoint file kinds and their suffixes (``<kind>_<step><suffix>``).
_CHECKPOINT_SUFFIX = {
    "model": ".zip",
    "teacher": ".npz",
    "state": ".json",
    "replay_buffer": ".pkl",
    "vecnormalize": ".pkl",
    "student": ".npz",
    "envs": ".npz",
}


class RecordsFormatError(ValueError):
    """A run directory was written by a records format this spalp cannot read."""


# ------------------------------------------------------------------------------ format marker
def write_format(run_dir: str | os.PathLike[str], kind: str) -> Path:
    """Mark ``run_dir`` as written in :data:`FORMAT_VERSION` by a run of ``kind``."""
    return write_json(Path(run_dir) / FORMAT, {"format_version": FORMAT_VERSION, "kind": kind})


def check_format(run_dir: str | os.PathLike[str]) -> int:
    """The records format version of ``run_dir`` (0 without ``format.json``).

    Raises :class:`RecordsFormatError` for a version newer than this spalp's, or a damaged
    marker.
    """
    path = Path(run_dir) / FORMAT
    if not path.is_file():
        return 0
    try:
        version = read_json(path)["format_version"]
    except (ValueError, KeyError, TypeError) as exc:
        raise RecordsFormatError(f"{path} is damaged: {exc}") from None
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise RecordsFormatError(f"{path}: format_version must be a positive integer")
    if version > FORMAT_VERSION:
        raise RecordsFormatError(
            f"{run_dir} was written in records format {version}; this spalp reads formats up to "
            f"{FORMAT_VERSION}: upgrade spalp to read it"
        )
    return version


# ------------------------------------------------------------------------------ JSON
def _plain(value: Any) -> Any:
    """JSON types only: numpy scalars and arrays, tuples and paths converted; inf/nan as text."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise TypeError(f"cannot write {type(value).__name__} to a JSON run file")


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as a JSON run file, atomically (see the module docstring)."""
    text = json.dumps(_plain(data), indent=2, sort_keys=True, allow_nan=False)
    return atomic_write_text(path, text + "\n")


def read_json(path: str | os.PathLike[str]) -> Any:
    """Read a JSON run file; ``ValueError`` naming the file when it is not valid JSON."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"{path} is not valid JSON: {exc}") from None


# ------------------------------------------------------------------------------ CSV and NPZ
def write_csv(
    path: str | os.PathLike[str], header: Sequence[str], rows: Iterable[Sequence[Any]]
) -> Path:
    """Write a CSV run file with a header row, atomically."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return atomic_write_text(path, buf.getvalue())


def _number(text: str) -> float:
    t = text.strip().lower()
    if t in ("true", "false"):
        return 1.0 if t == "true" else 0.0
    return math.nan if t == "" else float(t)  # float() reads "inf", "-inf", "nan" too


def read_csv(path: str | os.PathLike[str], required: Sequence[str] = ()) -> dict[str, np.ndarray]:
    """Numeric columns of a CSV run file as float64 ``(n_rows,)`` arrays, by header name.

    Raises ``ValueError`` naming the file for an empty file, missing ``required`` columns or a
    row with the wrong number of fields; a non-numeric cell reads as NaN.
    """
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path} is empty (expected a header row)")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise ValueError(f"{path} lacks column(s) {', '.join(missing)}; it has {', '.join(header)}")
    cols: dict[str, list[float]] = {h: [] for h in header}
    for line_no, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(header):
            raise ValueError(f"{path} line {line_no}: {len(row)} fields, header {len(header)}")
        for name, cell in zip(header, row, strict=True):
            try:
                cols[name].append(_number(cell))
            except ValueError:
                cols[name].append(math.nan)
    return {h: np.asarray(v, dtype=np.float64) for h, v in cols.items()}


def write_npz(path: str | os.PathLike[str], arrays: dict[str, np.ndarray]) -> Path:
    """Write arrays as a compressed ``.npz`` run file (no object arrays), atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


# ------------------------------------------------------------------------------ checkpoints
def checkpoint_file(kind: str, step: int) -> str:
    """A checkpoint part's file name: ``checkpoint_file("teacher", 500)`` is ``teacher_500.npz``."""
    if kind not in _CHECKPOINT_SUFFIX:
        raise ValueError(f"checkpoint kind must be one of {', '.join(_CHECKPOINT_SUFFIX)}")
    return f"{kind}_{int(step)}{_CHECKPOINT_SUFFIX[kind]}"


def checkpoint_steps(ckpt_dir: str | os.PathLike[str], kind: str) -> list[tuple[int, Path]]:
    """``(step, path)`` of every ``<kind>_<step>`` file in ``ckpt_dir``, by step."""
    suffix = _CHECKPOINT_SUFFIX[kind]
    d = Path(ckpt_dir)
    if not d.is_dir():
        return []
    found = []
    for p in d.iterdir():
        number = p.name[len(kind) + 1 : -len(suffix)]
        if p.name.startswith(f"{kind}_") and p.name.endswith(suffix) and number.isdigit():
            found.append((int(number), p))
    return sorted(found)
