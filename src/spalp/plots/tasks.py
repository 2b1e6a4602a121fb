"""The walker's test tasks over its task space at each run's last evaluation.

:func:`plot_test_tasks` reads each run's last ``evaluation.csv`` row through the records layer:
``percent_mastered`` and ``return_00``, ``return_01``, ... (one column per test task, in
test-set order). A task is mastered when its return is above the threshold, so the mastered
tasks of a row are its ``round(percent_mastered * n / 100)`` highest returns; the threshold
itself is marked where the run's settings name it (``[evaluation] threshold``).

The tasks' coordinates are not in the run's records: the caller passes them
(:class:`MasteryTasks`, e.g. built from the profile's test set of :mod:`spalp.rl.test_sets`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spalp.plots._mpl import PathLike, panel_grid, pyplot, save
from spalp.plots._runs import RunLike, as_records, training_settings
from spalp.records import EVALUATION, RunRecord

__all__ = ["MasteryTasks", "plot_test_tasks"]


@dataclass(frozen=True)
class MasteryTasks:
    """The test tasks of a mastery evaluation: ``tasks`` float64 (n, 2) in task units, in the
    order of the ``return_<i>`` columns, the ``names`` of the two task dimensions, and the
    profile's mastery ``threshold`` (return units; a run's ``[evaluation] threshold`` wins)."""

    tasks: np.ndarray
    names: Sequence[str]
    threshold: float | None = None

    def __post_init__(self) -> None:
        tasks = np.asarray(self.tasks, dtype=np.float64)
        if tasks.ndim != 2 or tasks.shape[1] != 2 or len(self.names) != 2:
            raise ValueError(f"a test-task map needs (n, 2) tasks and 2 names, got {tasks.shape}")
        object.__setattr__(self, "tasks", tasks)
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))


@dataclass(frozen=True)
class _Panel:
    """One run's last evaluation: its step, returns (n,), mastered flags (n,), threshold."""

    record: RunRecord
    step: int
    returns: np.ndarray
    mastered: np.ndarray
    threshold: float | None


def _panel(record: RunRecord, test_tasks: MasteryTasks) -> _Panel:
    """The run's last % mastered row (``ValueError`` when it does not fit the test tasks)."""
    evaluation = record.evaluation()
    columns = sorted(c for c in evaluation if c.startswith("return_"))
    n_tasks = len(test_tasks.tasks)
    if not columns or len(columns) > n_tasks:
        raise ValueError(
            f"{record.title}: {EVALUATION} has {len(columns)} return columns for "
            f"{n_tasks} test tasks"
        )
    returns = np.array([evaluation[c][-1] for c in columns])
    n_mastered = round(float(evaluation["percent_mastered"][-1]) * returns.size / 100.0)
    mastered = np.zeros(returns.size, dtype=bool)
    mastered[np.argsort(-returns, kind="stable")[:n_mastered]] = True
    cfg = (training_settings(record).get("resolved_config") or {}).get("evaluation") or {}
    threshold = cfg.get("threshold", test_tasks.threshold)
    if threshold is None:
        threshold = test_tasks.threshold
    return _Panel(
        record,
        int(evaluation["step"][-1]),
        returns,
        mastered,
        None if threshold is None else float(threshold),
    )


def plot_test_tasks(runs: Iterable[RunLike], out_png: PathLike, test_tasks: MasteryTasks) -> Path:
    """Each run's test tasks over the 2-D task space at its last evaluation (the walker).

    One panel per run: each test task at its coordinates in task units (axes named after the
    task dimensions), coloured by its episode return (one scale for all panels), a black-edged
    circle when mastered, a cross when not. ``runs``: run directories or records; runs without a
    % mastered row are left out. ``test_tasks``: the tasks of the ``return_<i>`` columns.
    ``ValueError`` when no run has a % mastered row.
    """
    records = [r for r in as_records(runs) if np.size(r.evaluation().get("percent_mastered", []))]
    if not records:
        raise ValueError("no run has a % mastered evaluation row yet")
    panels = [_panel(r, test_tasks) for r in records]
    plt = pyplot()
    from matplotlib.colors import Normalize

    returns = np.concatenate([p.returns for p in panels])
    lo, hi = float(returns.min()), float(returns.max())
    norm, cmap = Normalize(lo, hi if hi > lo else lo + 1.0), plt.get_cmap("viridis")
    fig, axes = panel_grid(len(panels), (4.6, 4.2), extra_width=1.0, constrained=True)
    for ax, p in zip(axes, panels, strict=True):
        _draw(ax, p, test_tasks, norm, cmap)
    bar = fig.colorbar(
        plt.cm.ScalarMappable(norm=norm, cmap=cmap),
        ax=axes,
        label="episode return at the last evaluation",
    )
    thresholds = {p.threshold for p in panels}
    threshold = thresholds.pop() if len(thresholds) == 1 else None
    if threshold is not None and lo <= threshold <= hi:
        bar.ax.axhline(threshold, color="k", lw=1.5)
        bar.ax.text(
            1.05,
            threshold,
            " mastery",
            transform=bar.ax.get_yaxis_transform(),
            va="center",
            fontsize="x-small",
        )
    _legend(fig, threshold)
    fig.suptitle(f"Test tasks at the last evaluation — {panels[0].record.env}")
    return save(fig, out_png)


def _draw(ax: Any, p: _Panel, test_tasks: MasteryTasks, norm: Any, cmap: Any) -> None:
    tasks, good = test_tasks.tasks[: p.returns.size], p.mastered
    ax.scatter(
        tasks[good, 0],
        tasks[good, 1],
        c=p.returns[good],
        cmap=cmap,
        norm=norm,
        marker="o",
        s=70,
        edgecolors="k",
        linewidths=1.2,
    )
    ax.scatter(
        tasks[~good, 0],
        tasks[~good, 1],
        c=p.returns[~good],
        cmap=cmap,
        norm=norm,
        marker="X",
        s=55,
        edgecolors="none",
    )
    ax.set_title(
        f"{p.record.teacher} | seed {p.record.seed}\nstep {p.step}: "
        f"{int(good.sum())}/{good.size} test tasks mastered",
        fontsize="medium",
    )
    ax.set_xlabel(f"{test_tasks.names[0]} (task units)")
    ax.set_ylabel(f"{test_tasks.names[1]} (task units)")
    ax.grid(alpha=0.3)


def _legend(fig: Any, threshold: float | None) -> None:
    from matplotlib.lines import Line2D

    above = "" if threshold is None else f" (return > {threshold:g})"
    fig.legend(
        handles=[
            Line2D(
                [],
                [],
                marker="o",
                ls="",
                mfc="0.8",
                mec="k",
                mew=1.2,
                ms=8,
                label=f"mastered{above}",
            ),
            Line2D([], [], marker="X", ls="", color="0.5", ms=8, label="not mastered"),
        ],
        loc="outside lower center",
        ncol=2,
        fontsize="small",
    )
