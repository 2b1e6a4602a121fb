"""The records layer: every run file named, written and read in one place.

Run kinds (the toy loop, the SB3 training callbacks) write through it, and ``spalp results`` and
``spalp.plots`` read through it; nothing else spells a run file's name. It sits above the teachers
(whose :class:`~spalp.teachers.FitRecord` it stores) and below ``spalp.rl`` and
``spalp.experiments``.

- :mod:`spalp.records.files`: the file names, the JSON / CSV / NPZ conventions, atomic writes,
  the records format version, checkpoint file names;
- :mod:`spalp.records.fits`: the fit log (``fits.csv``, ``mixtures.npz``) of every run kind;
- :mod:`spalp.records.runs`: :func:`read_run` for any run directory;
- :mod:`spalp.records.labels`: teacher labels;
- :mod:`spalp.records.teachers`: :func:`read_teacher`, a live teacher or a saved state file read
  as the figures read a run.
"""

from spalp.records.files import (
    CHECKPOINTS,
    CURVE,
    EVALUATION,
    FAILED,
    FITS,
    FORMAT,
    FORMAT_VERSION,
    LATEST,
    MIXTURES,
    REEVALUATION,
    SETTINGS,
    SPEC,
    SUMMARY,
    SWEEP,
    TABLE,
    TEACHER_STATE,
    TEST_SET,
    TRAINING,
    RecordsFormatError,
    check_format,
    checkpoint_file,
    checkpoint_steps,
    read_csv,
    read_json,
    write_csv,
    write_format,
    write_json,
    write_npz,
)
from spalp.records.fits import FitLog, Mixtures, MixtureSnapshot, read_fits, read_mixtures
from spalp.records.labels import label_variant, parse_teacher_label, teacher_label
from spalp.records.runs import (
    RunRecord,
    evaluation_metrics,
    find_runs,
    headline_column,
    is_run_dir,
    read_run,
)
from spalp.records.teachers import TeacherRecord, publishes_fits, read_source, read_teacher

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
    "FitLog",
    "MixtureSnapshot",
    "Mixtures",
    "RecordsFormatError",
    "RunRecord",
    "TeacherRecord",
    "check_format",
    "checkpoint_file",
    "checkpoint_steps",
    "evaluation_metrics",
    "find_runs",
    "headline_column",
    "is_run_dir",
    "label_variant",
    "parse_teacher_label",
    "publishes_fits",
    "read_csv",
    "read_fits",
    "read_json",
    "read_mixtures",
    "read_run",
    "read_source",
    "read_teacher",
    "teacher_label",
    "write_csv",
    "write_format",
    "write_json",
    "write_npz",
]
