"""A teacher read as the figures read a run: live, or from a saved state file.

:func:`read_teacher` takes a :class:`~spalp.teachers.Teacher` (from one's own training loop) or
the path of a state file written by :meth:`~spalp.teachers.Teacher.save` (read with
:meth:`~spalp.teachers.Teacher.load`: no pickles, every value checked) and returns a
:class:`TeacherRecord`, which answers the reads the figures make of a run (``fits()``,
``mixtures()``, ``title``) from the teacher's own :class:`~spalp.teachers.FitRecord` s and its
task-unit :meth:`~spalp.teachers.ALPGMM.history`. :func:`read_source` dispatches: a teacher or
a state file to :func:`read_teacher`, a directory to :func:`~spalp.records.read_run`.

A teacher loaded from a state file holds the log of each earlier fit but only the last fit's
window and mixture (see :class:`~spalp.teachers.FitRecord`); a live teacher holds every fit's.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spalp.records.fits import FitLog, Mixtures, MixtureSnapshot
from spalp.records.runs import RunRecord, read_run
from spalp.tasks import TaskSpace
from spalp.teachers import FitRecord, TaskHistory, Teacher

__all__ = ["TeacherRecord", "publishes_fits", "read_source", "read_teacher"]


@dataclass
class TeacherRecord:
    """A teacher, read (see the module docstring).

    Attributes
    ----------
    teacher, teacher_name: the teacher's registry name (the label figures show).
    task_space: its task space.
    n_episodes: episodes it has seen.
    path: the state file it was read from (``None`` for a live teacher).
    records: its fit records (``fits_``; empty for a teacher that publishes none).
    publishes_fits: whether the teacher publishes fit records (the ALP-GMM family).
    """

    teacher: str
    teacher_name: str
    task_space: TaskSpace
    n_episodes: int
    path: Path | None
    records: list[FitRecord]
    publishes_fits: bool
    history_: TaskHistory | None = None
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def title(self) -> str:
        """``"<teacher> | <n> episodes"``, and the state file's name when read from one."""
        where = f" | {self.path.name}" if self.path is not None else ""
        return f"{self.teacher} | {self.n_episodes} episodes{where}"

    def history(self) -> TaskHistory | None:
        """The episodes in task units (``None`` for a teacher without an episode history)."""
        return self.history_

    def fits(self) -> dict[str, np.ndarray] | None:
        """The fit log as ``fits.csv`` would hold it: columns as float64 ``(n_fits,)`` arrays;
        ``None`` for a teacher that publishes no fit records."""
        if not self.publishes_fits:
            return None
        log = self._log()
        names = list(log.rows[0]) if log.rows else ["episode", "k", "mean_alp", "criterion"]
        return {k: np.array([r[k] for r in log.rows], dtype=np.float64) for k in names}

    def mixtures(self) -> Mixtures | None:
        """The fits with a window or a mixture as :class:`~spalp.records.Mixtures` (unit-cube
        coordinates, as in ``mixtures.npz``); ``None`` for a teacher that publishes none."""
        if not self.publishes_fits:
            return None
        snapshots = [
            MixtureSnapshot(r.episode, r.window, r.weights, r.means, r.covariances)
            for r in self.records
            if r.tasks.shape[0] or r.has_mixture
        ]
        return Mixtures(self.task_space, snapshots)

    def curve(self) -> tuple[np.ndarray, np.ndarray, str]:
        """``(episodes, nan, "episodes")``: how far the teacher got (it has no test curve)."""
        return np.array([float(self.n_episodes)]), np.array([np.nan]), "episodes"

    def _log(self) -> FitLog:
        log = FitLog(".", self.task_space)  # in memory only: never flushed
        for r in self.records:
            log(r)
        return log


def publishes_fits(record: RunRecord | TeacherRecord) -> bool:
    """Whether the run's or teacher's teacher publishes fit records (by its registered class;
    an unknown name counts as one that does)."""
    if isinstance(record, TeacherRecord):
        return record.publishes_fits
    from spalp.teachers import get_class

    try:
        return bool(get_class(record.teacher_name).publishes_fits)
    except (KeyError, ValueError, TypeError):
        return True


def read_teacher(source: Teacher | str | os.PathLike[str]) -> TeacherRecord:
    """A :class:`TeacherRecord` of a live teacher or of a state file (``ValueError`` /
    :class:`~spalp.teachers.TeacherStateError` naming the file when it cannot be read)."""
    path = None
    if isinstance(source, Teacher):
        teacher = source
    else:
        path = Path(source)
        if not path.is_file():
            raise ValueError(f"{path} is not a teacher state file (no such file)")
        teacher = Teacher.load(path)
    records = list(getattr(teacher, "fits_", [])) if teacher.publishes_fits else []
    history = teacher.history() if callable(getattr(teacher, "history", None)) else None
    return TeacherRecord(
        teacher=teacher.name or type(teacher).__name__, teacher_name=teacher.name,
        task_space=teacher.task_space, n_episodes=int(teacher.n_episodes_), path=path,
        records=records, publishes_fits=teacher.publishes_fits, history_=history,
    )  # fmt: skip


def read_source(source: Any) -> RunRecord | TeacherRecord:
    """What a figure was given: a record as it is, a teacher or a state file (a ``.npz``
    file) through :func:`read_teacher`, anything else as a run directory (:func:`read_run`)."""
    if isinstance(source, RunRecord | TeacherRecord):
        return source
    if isinstance(source, Teacher):
        return read_teacher(source)
    if isinstance(source, str | os.PathLike) and Path(source).is_file():
        return read_teacher(source)
    return read_run(source)
