"""Where a teacher sampled and where it saw learning progress: :func:`plot_task_density`.

From a live teacher or its state file the figure uses every episode of the teacher's history
(:meth:`spalp.teachers.ALPGMM.history`: tasks in task units, each episode's plain ALP
``|r - r_nn|`` in the teacher's reward units). From a run directory, whose records hold no
episode history, it uses the episodes of the fit windows of ``mixtures.npz`` (unit-cube tasks
mapped to task units, and the ALP each fit was fitted on).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spalp.plots._mpl import PathLike, pyplot, save
from spalp.plots._runs import SourceLike, as_source
from spalp.plots.fits import _why_no_fit
from spalp.records import RunRecord, TeacherRecord
from spalp.tasks import TaskSpace

__all__ = ["plot_task_density", "sampled_tasks"]


def sampled_tasks(
    record: RunRecord | TeacherRecord,
) -> tuple[np.ndarray, np.ndarray, TaskSpace, str]:
    """``(tasks (n, d) in task units, alps (n,), task space, what they are)`` of a teacher's
    history or of a run's fit windows (see the module docstring); ``ValueError`` without any."""
    history = record.history() if isinstance(record, TeacherRecord) else None
    if history is not None and len(history):
        return history.tasks, history.alps, record.task_space, "every episode, plain ALP"
    mixtures = record.mixtures()
    windows = [s.X for s in mixtures.snapshots if s.X.size] if mixtures is not None else []
    if not windows:
        raise ValueError(f"{record.title}: no sampled tasks to show ({_why_no_fit(record)})")
    X = np.concatenate(windows)
    space = mixtures.task_space
    tasks = space.low + X[:, :-1] * (space.high - space.low)
    return tasks, X[:, -1], space, "the fit windows' episodes, ALP as fitted"


def plot_task_density(
    source: SourceLike,
    out_png: PathLike,
    *,
    dims: Sequence[int] | None = None,
    bins: int = 20,
) -> Path:
    """Two panels over the task space, in task units: how often each cell was sampled (left)
    and the mean ALP of its episodes (right; empty cells blank).

    ``source``: a live teacher, its state file, or a run directory / record. ``dims``: the two
    task dimensions shown when d >= 2 (default the first two; the others are marginalised);
    with d = 1 the panels are histograms over the task. ``bins``: cells per dimension.
    """
    record = as_source(source)
    tasks, alps, space, what = sampled_tasks(record)
    if isinstance(bins, bool) or not isinstance(bins, int) or not 1 <= bins <= 1000:
        raise ValueError(f"bins must be an integer in [1, 1000], got {bins!r}")
    cols = _dims(space, dims)
    plt = pyplot()
    fig, (ax_n, ax_a) = plt.subplots(1, 2, figsize=(11.0, 4.6), layout="constrained")
    if len(cols) == 1:
        _histograms(ax_n, ax_a, tasks[:, 0], alps, space, bins)
    else:
        _maps(fig, ax_n, ax_a, tasks[:, cols], alps, space, cols, bins)
    fig.suptitle(f"Sampled tasks and their ALP ({len(tasks)} episodes: {what})\n{record.title}")
    return save(fig, out_png)


def _dims(space: TaskSpace, dims: Sequence[int] | None) -> list[int]:
    if space.dim == 1:
        return [0]
    cols = [0, 1] if dims is None else [int(i) for i in dims]
    if len(cols) != 2 or len(set(cols)) != 2 or not all(0 <= i < space.dim for i in cols):
        raise ValueError(
            f"dims must be two different task dimensions in [0, {space.dim}), got {dims}"
        )
    return cols


def _label(space: TaskSpace, i: int) -> str:
    return f"{space.names[i]}  (task units)"


def _histograms(
    ax_n: Any, ax_a: Any, x: np.ndarray, alps: np.ndarray, space: TaskSpace, bins: int
) -> None:
    edges = np.linspace(space.low[0], space.high[0], bins + 1)
    counts, _ = np.histogram(x, edges)
    sums, _ = np.histogram(x, edges, weights=alps)
    mean = np.divide(sums, counts, out=np.full(bins, np.nan), where=counts > 0)
    width = np.diff(edges)
    ax_n.bar(edges[:-1], counts, width, align="edge", color="tab:blue")
    ax_a.bar(edges[:-1], np.nan_to_num(mean), width, align="edge", color="tab:orange")
    ax_n.set_ylabel("episodes")
    ax_a.set_ylabel("mean ALP")
    for ax in (ax_n, ax_a):
        ax.set_xlabel(_label(space, 0))
        ax.grid(alpha=0.3)


def _maps(
    fig: Any, ax_n: Any, ax_a: Any, xy: np.ndarray, alps: np.ndarray, space: TaskSpace,
    cols: list[int], bins: int,
) -> None:  # fmt: skip
    edges = [np.linspace(space.low[c], space.high[c], bins + 1) for c in cols]
    counts, ex, ey = np.histogram2d(xy[:, 0], xy[:, 1], bins=edges)
    sums, _, _ = np.histogram2d(xy[:, 0], xy[:, 1], bins=edges, weights=alps)
    mean = np.divide(sums, counts, out=np.full(counts.shape, np.nan), where=counts > 0)
    shown = np.ma.masked_where(counts == 0, counts)
    mesh_n = ax_n.pcolormesh(ex, ey, shown.T, cmap="Blues", shading="flat")
    mesh_a = ax_a.pcolormesh(ex, ey, np.ma.masked_invalid(mean).T, cmap="YlOrRd", shading="flat")
    fig.colorbar(mesh_n, ax=ax_n, label="episodes per cell")
    fig.colorbar(mesh_a, ax=ax_a, label="mean ALP of the cell's episodes")
    ax_n.set_title("sampling density")
    ax_a.set_title("learning progress")
    for ax in (ax_n, ax_a):
        ax.set_xlabel(_label(space, cols[0]))
        ax.set_ylabel(_label(space, cols[1]))
        ax.set_xlim(space.low[cols[0]], space.high[cols[0]])
        ax.set_ylim(space.low[cols[1]], space.high[cols[1]])
