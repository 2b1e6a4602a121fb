"""SPALP's alpha over episodes, from a run's ``fits.csv`` (:func:`plot_alpha`).

Every run kind writes the same fit log (:mod:`spalp.records.fits`); a SPALP fit's row holds the
``alpha`` in force after it (``inf`` while the squashing is off), whether the squashing was on
(``regularized``) and the fit window's mean shifted reward (``mean_reward``, in [-1, 0]).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from spalp.plots._mpl import PathLike, pyplot, save
from spalp.plots._runs import SourceLike, as_source
from spalp.records import FITS, RunRecord, TeacherRecord, parse_teacher_label, publishes_fits

__all__ = ["SPALP_COLUMNS", "off_spans", "plot_alpha", "read_spalp_fits", "reward_bound"]

#: The ``fits.csv`` columns only SPALP writes (the alpha figure needs them).
SPALP_COLUMNS = ("alpha", "regularized", "mean_reward")


def read_spalp_fits(record: RunRecord | TeacherRecord) -> dict[str, np.ndarray]:
    """The run's SPALP fit log: ``fits.csv`` columns as float64 ``(n_fits,)`` arrays.

    ``ValueError`` (saying why) for a run without a fit log (a random teacher writes none, or an
    empty one), a fit log without SPALP's columns, or one without rows yet (the bootstrap).
    """
    fits = record.fits()
    what = FITS if isinstance(record, RunRecord) else "fit records"
    if fits is None:
        raise ValueError(f"{record.title}: no {what} ({_why_no_fit(record)})")
    missing = [c for c in SPALP_COLUMNS if c not in fits]
    if missing and fits["episode"].size:
        raise ValueError(
            f"{record.title}: {what} has no {', '.join(missing)} column: alpha plots need SPALP"
        )
    if fits["episode"].size == 0:
        raise ValueError(f"{record.title}: no fit in {what} ({_why_no_fit(record)})")
    return fits


def reward_bound(
    record: RunRecord | TeacherRecord, fits: dict[str, np.ndarray] | None = None
) -> float | None:
    """The run's SPALP bound r_b (normalised reward units, in (-1, 0)), as its records hold it:
    a ``reward_bound`` column of ``fits``, the teacher option, or the label's ``rb=``; ``None``
    when none does (a run left at SPALP's default bound does not record it)."""
    column = (fits or {}).get("reward_bound")
    if column is not None and column.size and np.isfinite(column[-1]):
        return float(column[-1])
    value = record.options.get("teacher.reward_bound")
    if value is None:
        value = parse_teacher_label(record.teacher)[1]
    return None if value is None else float(value)


def off_spans(episodes: np.ndarray, off: np.ndarray, end: float) -> list[tuple[float, float]]:
    """Episode intervals ``[start, stop)`` during which the squashing was off.

    ``episodes``, ``off``: (n_fits,) fit episodes and whether each fit left the squashing off;
    fit ``i`` decides for the episodes from ``episodes[i]`` to the next fit (the last: ``end``).
    Adjacent intervals are merged.
    """
    stops = np.append(episodes[1:], max(end, episodes[-1]))
    spans: list[tuple[float, float]] = []
    for e0, e1, o in zip(episodes, stops, off, strict=True):
        if not o:
            continue
        if spans and spans[-1][1] == e0:
            spans[-1] = (spans[-1][0], float(e1))
        else:
            spans.append((float(e0), float(e1)))
    return spans


def _run_end(record: RunRecord | TeacherRecord, episodes: np.ndarray) -> float:
    """The run's last episode: the toy curve's last row, else one fit interval past the last
    fit (RL curves count env steps, not episodes)."""
    x, _, x_name = record.curve()
    if x_name == "episodes" and x.size and float(x.max()) >= episodes[-1]:
        return float(x.max())
    gap = float(np.median(np.diff(episodes))) if episodes.size > 1 else 1.0
    return float(episodes[-1] + gap)


def plot_alpha(run: SourceLike, out_png: PathLike) -> Path:
    """SPALP's alpha over episodes, with the periods where the squashing was off shaded.

    Top panel: the alpha in force after each fit (log scale, unitless; a step function, alpha
    changes only at fits). While the squashing is off alpha is not updated: the last solved alpha
    is drawn dotted and the period shaded grey (the paper's "Evolution of alpha"). Bottom panel:
    the fit window's mean shifted reward (normalised, in [-1, 0]) against the bound r_b (dashed).
    ``run``: a run directory or record, a live SPALP teacher or its saved state file (its fit
    records). ``ValueError`` for a run without SPALP fits.
    """
    record = as_source(run)
    fits = read_spalp_fits(record)
    ep = fits["episode"]
    on = (fits["regularized"] > 0.5) & np.isfinite(fits["alpha"]) & (fits["alpha"] > 0)
    end = _run_end(record, ep)
    r_b = reward_bound(record, fits)
    bound = "not recorded" if r_b is None else f"{r_b:g}"
    plt = pyplot()
    fig, (ax_a, ax_r) = plt.subplots(
        2, 1, figsize=(8.5, 6.0), sharex=True, gridspec_kw={"height_ratios": [3, 2]}
    )
    for ax in (ax_a, ax_r):
        for i, (s0, s1) in enumerate(off_spans(ep, ~on, end)):
            ax.axvspan(
                s0,
                s1,
                color="0.85",
                lw=0,
                label="squashing off (plain ALP-GMM)" if i == 0 else None,
            )
    _alpha_panel(ax_a, ep, fits["alpha"], on, end)
    ax_a.set_title(
        f"Evolution of alpha — {record.title}\n"
        f"{int(on.sum())} of {ep.size} fits squashed, r_b = {bound}"
    )
    ax_r.plot(
        ep,
        fits["mean_reward"],
        color="tab:green",
        lw=1.5,
        marker=".",
        ms=3,
        label="fit window mean reward",
    )
    rungs = fits.get("reward_bound")
    if rungs is not None and np.unique(rungs).size > 1:  # a ladder: the bound in force per fit
        x, y = np.append(ep, end), np.append(rungs, rungs[-1])
        ax_r.step(x, y, where="post", color="tab:red", ls="--", lw=1.2, label="r_b (ladder)")
    elif r_b is not None:
        ax_r.axhline(r_b, color="tab:red", ls="--", lw=1.2, label=f"bound r_b = {bound}")
    ax_r.set_ylabel("mean shifted reward\n(normalised, in [-1, 0])")
    ax_r.set_xlabel("episodes")
    ax_r.grid(alpha=0.3)
    ax_r.legend(fontsize="small", loc="best")
    fig.tight_layout()
    return save(fig, out_png)


def _alpha_panel(ax: Any, ep: np.ndarray, alpha: np.ndarray, on: np.ndarray, end: float) -> None:
    """alpha as steps: solid where the squashing is on, dotted where the last one is held."""
    if not on.any():
        ax.text(
            0.5,
            0.5,
            "squashing never switched on:\nalpha = inf at every fit",
            transform=ax.transAxes,
            ha="center",
            va="center",
        )
        ax.set_ylabel("alpha")
        ax.set_yticks([])
        ax.grid(alpha=0.3)
        return
    held = np.where(on, alpha, np.nan)
    plateau = held.copy()
    for i in range(1, plateau.size):  # the last solved alpha, carried through the off periods
        if not on[i]:
            plateau[i] = plateau[i - 1]
    x = np.append(ep, end)
    ax.step(
        x,
        np.append(plateau, plateau[-1]),
        where="post",
        color="tab:blue",
        lw=1.0,
        ls=":",
        label="alpha held while off",
    )
    ax.step(
        x,
        np.append(held, held[-1]),
        where="post",
        color="tab:blue",
        lw=1.8,
        label="alpha (squashing on)",
    )
    ax.plot(ep[on], alpha[on], "o", color="tab:blue", ms=2.5)
    ax.set_yscale("log")
    from matplotlib.ticker import FuncFormatter, NullFormatter

    plain = FuncFormatter(lambda v, _pos: f"{v:.3g}")  # 0.45, 2, 100 rather than 4.5x10^-1
    ax.yaxis.set_major_formatter(plain)
    narrow = float(alpha[on].max()) < 10.0 * float(alpha[on].min())
    ax.yaxis.set_minor_formatter(plain if narrow else NullFormatter())
    ax.set_ylabel("alpha (log scale; unitless)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small", loc="best")


def _why_no_fit(record: RunRecord | TeacherRecord) -> str:
    """Why a run's fit log is empty: a teacher that publishes no fit records (random, the
    baselines), or one still in its bootstrap."""
    if not publishes_fits(record):
        return f"the {record.teacher_name} teacher publishes no ALP mixture fits"
    return "the teacher is still in its bootstrap"
