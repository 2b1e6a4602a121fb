"""Runs as the figures take them: run directories or :class:`~spalp.records.RunRecord` objects;
the figures of one teacher also take a live teacher or a saved state file
(:class:`~spalp.records.TeacherRecord`).

Everything read here goes through :mod:`spalp.records` (``read_run`` / ``read_source`` and the
record's readers).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from spalp.plots._mpl import PathLike
from spalp.records import RunRecord, TeacherRecord, read_run, read_source

__all__ = [
    "RunLike",
    "SourceLike",
    "as_record",
    "as_records",
    "as_source",
    "by_env_and_teacher",
    "first_seeds",
    "teacher_order",
    "training_settings",
]

#: What a figure function takes for a run: its directory or its record.
RunLike = PathLike | RunRecord
#: What a figure of one teacher takes: a run, a live teacher, a state file or their record.
SourceLike = RunLike | TeacherRecord | Any


def as_record(run: RunLike) -> RunRecord:
    """``run`` itself if it is a record, else :func:`spalp.records.read_run` of the directory."""
    return run if isinstance(run, RunRecord) else read_run(run)


def as_source(source: SourceLike) -> RunRecord | TeacherRecord:
    """A run or a teacher, read: :func:`spalp.records.read_source` (a record as it is; a
    :class:`~spalp.teachers.Teacher` or a state ``.npz`` file as a :class:`TeacherRecord`)."""
    return read_source(source)


def as_records(runs: RunLike | Iterable[RunLike]) -> list[RunRecord]:
    """A list of records from one run or several (directories or records)."""
    if isinstance(runs, RunRecord | str | Path):
        return [as_record(runs)]
    return [as_record(r) for r in runs]


def by_env_and_teacher(records: Iterable[RunRecord]) -> dict[str, dict[str, list[RunRecord]]]:
    """``{env label: {teacher label: [records]}}``, keys in order of first appearance."""
    out: dict[str, dict[str, list[RunRecord]]] = {}
    for r in records:
        out.setdefault(r.env, {}).setdefault(r.teacher, []).append(r)
    return out


def teacher_order(records: Iterable[RunRecord]) -> list[str]:
    """The teacher labels of ``records``, each once, in order of first appearance."""
    return list(dict.fromkeys(r.teacher for r in records))


def first_seeds(records: Iterable[RunRecord]) -> list[RunRecord]:
    """The run with the lowest seed of each (env label, teacher label), sorted by path."""
    firsts: dict[tuple[str, str], RunRecord] = {}
    for r in sorted(records, key=lambda r: (r.seed, str(r.path))):
        firsts.setdefault((r.env, r.teacher), r)
    return sorted(firsts.values(), key=lambda r: str(r.path))


def training_settings(record: RunRecord) -> dict[str, Any]:
    """The ``spalp train`` settings (``run.json``) of an RL run, also of an RL sweep run (read
    from its ``train/`` directory); empty for a run without them (a toy run)."""
    if record.source == "train":
        return record.spec
    if record.data_dir != record.path:
        return read_run(record.data_dir).spec
    return {}
