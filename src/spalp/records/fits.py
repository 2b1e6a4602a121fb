"""The fit log of a run: ``fits.csv`` and ``mixtures.npz``, written from the teacher's records.

:class:`FitLog` is a fit listener (:meth:`spalp.teachers.Teacher.add_fit_listener`): it keeps
every :class:`~spalp.teachers.FitRecord` the teacher publishes and :meth:`FitLog.flush` writes
both files. The toy loop and the SB3 callbacks use the same class, so every run kind has the
same files:

``fits.csv``
    one row per fit, the teacher's fit-log values: ``episode, k, mean_alp, criterion`` (SPALP
    adds ``alpha, regularized, mean_reward`` and its bound ``reward_bound``).
``mixtures.npz``
    ``fit_episodes`` (n,) int64; ``task_low``, ``task_high`` (d,) and ``task_names`` (d,) of the
    task space; per fit ``i``: ``fit{i}_X`` (w, d + 1), the fit window (unit-cube tasks, then the
    ALP the EM was fitted on), and for a fit with a mixture ``fit{i}_weights`` (k,),
    ``fit{i}_means`` (k, d + 1) and ``fit{i}_covariances`` (k, d + 1, d + 1) (unit cube, ALP
    last). All float64.

:func:`read_fits` and :func:`read_mixtures` are their readers.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from spalp.records.files import FITS, MIXTURES, read_csv, write_csv, write_npz
from spalp.tasks import TaskSpace
from spalp.teachers.fits import FitRecord

__all__ = ["FitLog", "MixtureSnapshot", "Mixtures", "read_fits", "read_mixtures"]


class FitLog:
    """Collects a teacher's fit records and writes the run's ``fits.csv`` and ``mixtures.npz``.

    Parameters
    ----------
    run_dir: the run directory.
    task_space: the teacher's task space (stored for task units and names).
    """

    def __init__(self, run_dir: str | os.PathLike[str], task_space: TaskSpace):
        self.run_dir = Path(run_dir)
        self.task_space = task_space
        self.rows: list[dict[str, float]] = []
        self.arrays: list[dict[str, np.ndarray]] = []

    def __call__(self, record: FitRecord) -> None:
        """Keep ``record`` (the listener interface)."""
        row = dict(record.log)
        if record.reward_bound is not None:
            row["reward_bound"] = float(record.reward_bound)
        self.rows.append(row)
        arrays = {"X": record.window}
        if record.has_mixture:
            arrays.update(
                weights=record.weights, means=record.means, covariances=record.covariances
            )
        self.arrays.append(arrays)

    def __len__(self) -> int:
        return len(self.rows)

    def resume(self, n_episodes: int) -> None:
        """Continue a run whose teacher was restored at ``n_episodes``: keep the stored fits made
        up to then, drop the later ones (they will be made again)."""
        if not (self.run_dir / FITS).is_file():
            return
        columns = read_fits(self.run_dir)
        mixtures = read_mixtures(self.run_dir) if (self.run_dir / MIXTURES).is_file() else None
        keep = [i for i, e in enumerate(columns.get("episode", [])) if e <= n_episodes]
        names = list(columns)
        self.rows = [{k: float(columns[k][i]) for k in names} for i in keep]
        self.arrays = [mixtures.snapshots[i].arrays() for i in keep] if mixtures else []
        if mixtures is None or len(self.arrays) != len(self.rows):
            raise ValueError(
                f"{self.run_dir / MIXTURES} does not hold the {len(self.rows)} fits of "
                f"{self.run_dir / FITS}: the run's fit log is damaged"
            )

    def flush(self) -> None:
        """Write ``fits.csv`` and ``mixtures.npz`` (atomically, each as a whole)."""
        header = list(self.rows[0]) if self.rows else ["episode", "k", "mean_alp", "criterion"]
        write_csv(self.run_dir / FITS, header, [[r[k] for k in header] for r in self.rows])
        snapshots: dict[str, np.ndarray] = {
            "fit_episodes": np.array([int(r["episode"]) for r in self.rows], dtype=np.int64),
            "task_low": self.task_space.low,
            "task_high": self.task_space.high,
            "task_names": np.array(self.task_space.names, dtype=str),
        }
        for i, arrays in enumerate(self.arrays):
            snapshots.update({f"fit{i}_{k}": np.asarray(v, np.float64) for k, v in arrays.items()})
        write_npz(self.run_dir / MIXTURES, snapshots)


def read_fits(run_dir: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """``fits.csv`` of a run: its columns as float64 ``(n_fits,)`` arrays."""
    return read_csv(Path(run_dir) / FITS, ("episode", "k"))


@dataclass(frozen=True)
class MixtureSnapshot:
    """One fit of ``mixtures.npz`` (unit-cube task coordinates, the ALP last; see above)."""

    episode: int
    X: np.ndarray
    weights: np.ndarray | None = None
    means: np.ndarray | None = None
    covariances: np.ndarray | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        """The snapshot's arrays under their ``mixtures.npz`` suffixes."""
        out = {"X": self.X}
        if self.weights is not None:
            out.update(weights=self.weights, means=self.means, covariances=self.covariances)
        return out


@dataclass(frozen=True)
class Mixtures:
    """``mixtures.npz`` of a run: the task space and one :class:`MixtureSnapshot` per fit."""

    task_space: TaskSpace
    snapshots: list[MixtureSnapshot]

    @property
    def episodes(self) -> np.ndarray:
        """int64 ``(n_fits,)``: the episode of each fit."""
        return np.array([s.episode for s in self.snapshots], dtype=np.int64)

    def nearest(self, episode: float) -> MixtureSnapshot:
        """The snapshot of the fit closest to ``episode`` (the earlier one on a tie)."""
        if not self.snapshots:
            raise ValueError("the run has no fits")
        gaps = np.abs(self.episodes - episode)
        return self.snapshots[int(np.argmin(gaps))]


def read_mixtures(run_dir: str | os.PathLike[str]) -> Mixtures:
    """Read ``mixtures.npz`` (no pickles); ``ValueError`` naming the file when it is damaged."""
    path = Path(run_dir) / MIXTURES
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError) as exc:
        raise ValueError(f"{path} is damaged or not a mixtures file: {exc}") from None
    try:
        episodes = [int(e) for e in data["fit_episodes"]]
        names = tuple(str(n) for n in data["task_names"]) if "task_names" in data else None
        space = TaskSpace(data["task_low"], data["task_high"], names=names)
        snapshots = [_snapshot(data, i, e) for i, e in enumerate(episodes)]
    except (KeyError, ValueError, TypeError) as exc:
        raise ValueError(f"{path} is damaged: {exc}") from None
    return Mixtures(space, snapshots)


def _snapshot(data: dict[str, np.ndarray], i: int, episode: int) -> MixtureSnapshot:
    X = np.asarray(data[f"fit{i}_X"], dtype=np.float64)
    if f"fit{i}_weights" not in data:
        return MixtureSnapshot(episode, X)
    keys = ("weights", "means", "covariances")
    parts = [np.asarray(data[f"fit{i}_{k}"], np.float64) for k in keys]
    if not all(np.isfinite(p).all() for p in parts) or not math.isfinite(X[:, :-1].sum()):
        raise ValueError(f"fit {i} holds non-finite values")
    return MixtureSnapshot(episode, X, *parts)
