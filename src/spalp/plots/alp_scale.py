"""The scale of the ALP column the mixture fits saw, and the figures of ``spalp reproduce beyond``.

:func:`plot_alp_scale`: per environment label a panel, per teacher label a line, the median over
seeds of each fit's mean ALP (the ``mean_alp`` of ``fits.csv``: the column the EM clustered on,
after any squashing and ``alp_scale``) over episodes, on a log scale, with the covariance floor's
standard deviation (``sqrt(reg_covar)``, 1e-3 by default) drawn dashed: an ALP column far below it
carries nothing into the fit (docs/results/beyond.md, mechanism 1).

:func:`plot_beyond`: the figures of a ``spalp reproduce beyond`` directory, from its held-out runs:
``curves.png`` (% mastered, mean +- SE), ``alp_scale.png``, and ``alpha_<row>_<variant>.png``
(SPALP's alpha, the first held-out seed of each SPALP variant on each row).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from spalp._paths import safe_dir
from spalp.plots._mpl import PathLike, panel_grid, save, slug
from spalp.plots._runs import RunLike, as_records, by_env_and_teacher, first_seeds, teacher_order
from spalp.plots._style import legend_names, teacher_styles
from spalp.plots.curves import plot_curves
from spalp.plots.fits import plot_alpha
from spalp.records import RunRecord, find_runs, read_run

__all__ = ["plot_alp_scale", "plot_beyond"]

#: The mixture's default covariance floor (``reg_covar``), as a standard deviation.
REG_COVAR_STD = 1e-3


def _median_curve(fits: list[dict[str, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """``(episodes, median mean ALP)`` over the runs' fit logs, at the episodes every run fitted
    at."""
    logs = [f for f in fits if f["episode"].size]
    if not logs:
        return np.zeros(0), np.zeros(0)
    n = min(f["episode"].size for f in logs)
    table = np.stack([f["mean_alp"][:n] for f in logs])
    return logs[0]["episode"][:n], np.median(table, axis=0)


def plot_alp_scale(runs: Iterable[RunLike], out_png: PathLike) -> Path:
    """The fits' mean ALP over episodes (log scale), median over seeds (see the module).

    ``ValueError`` when no run has a fit log with rows (random, RIAC and Covar-GMM publish none).
    """
    fits = {}  # each run's fits.csv, read once
    for r in as_records(runs):
        log = r.fits()
        if log is not None:
            fits[id(r)] = (r, log)
    records = [r for r, _ in fits.values()]
    groups = by_env_and_teacher(records)
    if not groups:
        raise ValueError("no run has a fit log (fits.csv) with ALP mixture fits")
    styles = teacher_styles(teacher_order(records))
    fig, axes = panel_grid(len(groups), (5.2, 3.9))
    for ax, (env, by_teacher) in zip(axes, groups.items(), strict=True):
        names = legend_names(by_teacher, styles)
        for teacher, group in by_teacher.items():
            ep, alp = _median_curve([fits[id(r)][1] for r in group])
            shown = alp > 0  # a log axis cannot show fits whose window held no progress yet
            ax.plot(ep[shown], alp[shown], color=styles[teacher].colour, lw=1.5,
                    label=f"{names[teacher]} (n={len(group)})")  # fmt: skip
        ax.axhline(REG_COVAR_STD, color="0.3", ls="--", lw=1, label="sqrt(reg_covar) = 1e-3")
        ax.set_yscale("log")
        ax.set_title(env)
        ax.set_xlabel("episodes")
        ax.set_ylabel("mean ALP of the fit window (log)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize="x-small", loc="best")
    fig.suptitle("Scale of the ALP column the mixture fits saw: median over seeds")
    fig.tight_layout()
    return save(fig, out_png)


def plot_beyond(protocol_dir: PathLike, out_dir: PathLike | None = None) -> list[Path]:
    """The figures of a ``spalp reproduce beyond`` directory (``heldout/`` runs) into ``out_dir``
    (default ``<protocol_dir>/figures``); returns the paths written."""
    root = Path(protocol_dir)
    out = Path(out_dir) if out_dir is not None else safe_dir(root, root / "figures", create=False)
    records = [read_run(p) for p in find_runs(root / "heldout")]
    records = [r for r in records if r.summary is not None]
    if not records:
        raise ValueError(f"{root / 'heldout'} holds no finished held-out run")
    written = [plot_curves(records, out / "curves.png")]
    written.append(plot_alp_scale(records, out / "alp_scale.png"))
    return written + _alpha_figures(records, out)


def _alpha_figures(records: list[RunRecord], out: Path) -> list[Path]:
    """``alpha_<row>_<teacher label>.png`` for the first seed of every SPALP run group."""
    return [plot_alpha(r, out / f"alpha_{slug(r.env)}_{slug(r.teacher)}.png")
            for r in first_seeds(x for x in records if x.teacher_name == "spalp")]  # fmt: skip
