"""A training run directory: its files, its ``run.json``, and the lock a training holds.

The file names and the JSON convention are the records layer's (:mod:`spalp.records.files`)::

    RUN_DIR/run.json          the run's settings (profile, teacher, seed, n_envs, resolved config)
    RUN_DIR/evaluation.csv    one row per evaluation (see spalp.rl.eval_logs)
    RUN_DIR/reevaluation.csv  the rows of ``spalp evaluate``
    RUN_DIR/fits.csv, mixtures.npz   every teacher fit (for ``spalp plot``)
    RUN_DIR/tb/               TensorBoard event files (SB3's, plus teacher/, curriculum/, eval/)
    RUN_DIR/checkpoints/      model_<step>.zip, teacher_<step>.npz, state_<step>.json, latest.json
    RUN_DIR/.lock             held (flock) by the training working there
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from spalp._lock import DirectoryLockedError, directory_lock
from spalp.records import CHECKPOINTS, EVALUATION, REEVALUATION, SETTINGS, read_json

__all__ = [
    "CKPT_DIR",
    "EVAL_FILE",
    "REEVAL_FILE",
    "RUN_FILE",
    "RunLockedError",
    "read_run_file",
    "run_lock",
]

#: The records layer's names, under the names ``spalp.rl.train`` has always exported.
RUN_FILE = SETTINGS
EVAL_FILE = EVALUATION
REEVAL_FILE = REEVALUATION
CKPT_DIR = CHECKPOINTS

_HINT = "wait for it to finish, or train into another --out directory"


class RunLockedError(DirectoryLockedError):
    """Another process trains in the run directory (holds ``<run_dir>/.lock``)."""


def read_run_file(run_dir: Path) -> dict[str, Any]:
    """The settings in ``run_dir/run.json`` (``ValueError`` when there is none)."""
    run_file = run_dir / RUN_FILE
    if not run_file.is_file():
        raise ValueError(f"{run_dir} is not a spalp run directory ({RUN_FILE} missing)")
    return read_json(run_file)


@contextmanager
def run_lock(run_dir: Path, *, resume: bool) -> Iterator[Path]:
    """Hold ``run_dir``'s lock for the block (:class:`RunLockedError` at once if it is held).

    Taken before anything is read or written: two trainings of one run directory would interleave
    their checkpoints, and the fresh-run check would race. A directory that this call created is
    removed again when the block fails before anything but the lock file was written there, so
    that a refused run leaves no directory behind. Yields the lock file's path.
    """
    if resume and not (run_dir / RUN_FILE).is_file():  # checked again under the lock
        raise ValueError(f"cannot resume: {run_dir} holds no run ({RUN_FILE} missing)")
    created = not run_dir.exists()
    lock_args = ("training run directory", _HINT, RunLockedError, "training")
    with directory_lock(run_dir, *lock_args) as lock:
        try:
            yield lock
        except BaseException:
            if created:
                _remove_if_only(run_dir, lock)
            raise


def _remove_if_only(directory: Path, lock: Path) -> None:
    """Remove ``directory`` if it holds nothing but its ``lock`` file (still held: no race)."""
    if [p.name for p in directory.iterdir()] == [lock.name]:
        lock.unlink()
        try:
            directory.rmdir()
        except OSError:  # another process put something there meanwhile: leave it
            pass
