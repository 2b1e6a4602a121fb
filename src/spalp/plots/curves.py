"""Learning curves over seeds: % mastered (:func:`plot_curves`) and test-set evaluations
(:func:`plot_eval_curve`), each line the mean over a teacher label's seeds with a band of one
standard error (:func:`mean_se`, the one place it is computed)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from spalp.plots._mpl import PathLike, panel_grid, save
from spalp.plots._runs import RunLike, as_records, by_env_and_teacher, teacher_order
from spalp.plots._style import legend_names, teacher_styles

__all__ = ["mean_se", "plot_curves", "plot_eval_curve"]

#: Line styles and markers of the evaluation columns of one teacher label (first: solid, dots);
#: the teacher's colour is the same for all its columns.
_STYLES = ("-", "--", ":", "-.")
_MARKERS = ("o", "s", "^", "D")


def mean_se(
    curves: list[tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, standard error and seed count over seeds at every x any seed has a value at.

    ``curves``: one ``(x, y)`` pair of (n_i,) arrays per seed. Returns ``(xs, mean, se, n)``, each
    of shape (m,), over the sorted union of the x values. A seed counts only where it has a
    finite value, so a shorter (unfinished) seed ends early instead of truncating the others. The
    standard error is :func:`scipy.stats.sem` (``ddof = 1``); 0 where only one seed has a value.
    """
    from scipy import stats

    xs = np.unique(np.concatenate([np.asarray(x, np.float64) for x, _ in curves]))
    table = np.full((len(curves), xs.size), np.nan)
    for i, (x, y) in enumerate(curves):
        table[i, np.searchsorted(xs, x)] = y
    finite = np.isfinite(table)
    n = finite.sum(axis=0)
    keep = n > 0
    xs, table, finite, n = xs[keep], table[:, keep], finite[:, keep], n[keep]
    mean = np.array([table[f, j].mean() for j, f in enumerate(finite.T)])
    se = np.array([stats.sem(table[f, j]) if f.sum() > 1 else 0.0 for j, f in enumerate(finite.T)])
    return xs, mean, se, n


def _band(
    ax: Any, curves: list[tuple[np.ndarray, np.ndarray]], colour: Any, label: str, **line: Any
) -> None:
    """Draw the mean line of ``curves`` with its +- one standard error band."""
    xs, mean, se, n = mean_se(curves)
    ax.plot(xs, mean, color=colour, lw=1.8, label=f"{label} (n={int(n.max())})", **line)
    ax.fill_between(xs, mean - se, mean + se, color=colour, alpha=0.2, lw=0)


def _finish(ax: Any, title: str, xlabel: str, ylabel: str) -> None:
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)


def _legends(fig: Any, axes: list[Any]) -> None:
    """One legend per panel, or, where every panel of several has the same entries, one legend
    for all: in the grid's first unused slot, or below the panels when the grid is full."""
    entries = [ax.get_legend_handles_labels() for ax in axes]
    if len(axes) < 2 or any(labels != entries[0][1] for _, labels in entries):
        for ax in axes:
            ax.legend(fontsize="small", loc="best")
        return
    handles, labels = entries[0]
    spare = [ax for ax in fig.axes if ax not in axes]
    if spare:
        spare[0].set_visible(True)
        spare[0].axis("off")
        spare[0].legend(handles, labels, loc="center", frameon=False)
    else:
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0),
                   ncol=min(len(labels), 5), frameon=False)  # fmt: skip


def plot_curves(runs: Iterable[RunLike], out_png: PathLike) -> Path:
    """% mastered over episodes (toy) or env steps (RL): mean +- SE over seeds per teacher.

    ``runs``: run directories or records (:meth:`~spalp.records.RunRecord.curve`: the toy's
    ``curve.csv``, an RL run's headline evaluation column). One panel per environment label (in a
    grid of up to three columns), one line per teacher label, named and coloured by its variant
    alike in every panel and figure (:mod:`spalp.plots._style`); one legend for all the panels
    where they have the same lines, else one per panel.
    Returns the PNG path; ``ValueError`` when no run has a curve row yet.
    """
    records = as_records(runs)
    curves = {id(r): r.curve() for r in records}
    with_rows = [r for r in records if curves[id(r)][0].size]
    if not with_rows:
        raise ValueError("no run has curve rows yet (curve.csv or evaluation.csv)")
    groups = by_env_and_teacher(with_rows)
    styles = teacher_styles(teacher_order(with_rows))
    fig, axes = panel_grid(len(groups), (5.2, 3.9))
    for ax, (env, by_teacher) in zip(axes, groups.items(), strict=True):
        names = legend_names(by_teacher, styles)
        for teacher, group in by_teacher.items():
            curve = [curves[id(r)][:2] for r in group]
            _band(ax, curve, styles[teacher].colour, names[teacher])
        panel = [r for g in by_teacher.values() for r in g]
        x_names = sorted({curves[id(r)][2] for r in panel})
        toy = all(r.kind == "toy" for r in panel)
        _finish(ax, env, " / ".join(x_names), "mastered (%)" if toy else "headline metric (%)")
    _legends(fig, axes)
    fig.suptitle("% mastered: mean ± standard error over seeds (n = number of seeds)")
    fig.tight_layout()
    return save(fig, out_png)


def _eval_columns(evaluation: dict[str, np.ndarray]) -> list[str]:
    """The curve columns of an RL run's evaluation: ``percent_mastered``, the rate columns, or
    ``mean_return`` (a gym env evaluated without a threshold)."""
    if "percent_mastered" in evaluation:
        return ["percent_mastered"]
    rates = [c for c in evaluation if "_rate_" in c]
    return rates or (["mean_return"] if "mean_return" in evaluation else [])


def plot_eval_curve(runs: Iterable[RunLike], out_png: PathLike) -> Path:
    """Test-set evaluations of RL runs over env steps: mean +- SE over seeds per teacher.

    One panel per environment label: % of the test tasks mastered (walker), or each success-rate
    column (ball catching, point mass: the target set solid with filled dots, the uniform set
    dashed with hollow squares), in percent; a teacher has one colour in every panel. Reads
    each run's ``evaluation.csv`` (:meth:`~spalp.records.RunRecord.evaluation`).
    Returns the PNG path; ``ValueError`` when no run has an evaluation row yet.
    """
    records = as_records(runs)
    evals = {id(r): r.evaluation() for r in records}
    with_rows = [
        r
        for r in records
        if evals[id(r)].get("step", np.zeros(0)).size and _eval_columns(evals[id(r)])
    ]
    if not with_rows:
        raise ValueError("no run has evaluation.csv rows yet")
    groups = by_env_and_teacher(with_rows)
    styles = teacher_styles(teacher_order(with_rows))
    fig, axes = panel_grid(len(groups), (6.0, 4.3))
    for ax, (env, by_teacher) in zip(axes, groups.items(), strict=True):
        rates = returns = False
        names = legend_names(by_teacher, styles)
        for teacher, group in by_teacher.items():
            columns = _eval_columns(evals[id(group[0])])
            rates = rates or columns not in (["percent_mastered"], ["mean_return"])
            returns = columns == ["mean_return"]
            for j, col in enumerate(columns):
                curves = [
                    (evals[id(r)]["step"], evals[id(r)][col]) for r in group if col in evals[id(r)]
                ]
                plain = col in ("percent_mastered", "mean_return")
                name = names[teacher] if plain else f"{names[teacher]}: {col}"
                _band(
                    ax, curves, styles[teacher].colour, name, ls=_STYLES[j % len(_STYLES)],
                    marker=_MARKERS[j % len(_MARKERS)], ms=3.5, mfc="white" if j else None,
                )  # fmt: skip
        ylabel = "success rate (%)" if rates else "test tasks mastered (%)"
        if returns and not rates:
            ylabel = "mean test return"
        _finish(ax, env, "environment steps", ylabel)
    _legends(fig, axes)
    fig.suptitle("Test-set evaluation: mean ± standard error over seeds (n = number of seeds)")
    fig.tight_layout()
    return save(fig, out_png)
