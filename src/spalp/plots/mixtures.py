"""The teacher's mixtures over the task space, from a run's ``mixtures.npz``.

Each fit's snapshot (:class:`spalp.records.MixtureSnapshot`) holds the fit window ``X`` (w, d + 1)
and the Gaussians (means (k, d + 1), covariances (k, d + 1, d + 1)) in unit-cube task
coordinates with the ALP last; the figure maps the task coordinates to task units with the task
space stored beside them (``x = low + u * (high - low)``, covariances scaled by the widths).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spalp.plots._mpl import PathLike, pyplot, save
from spalp.plots._runs import SourceLike, as_source
from spalp.plots.fits import _why_no_fit
from spalp.records import MIXTURES, Mixtures, MixtureSnapshot, RunRecord, TeacherRecord
from spalp.tasks import TaskSpace

__all__ = ["PAPER_MIXTURE_EPISODES", "ellipse_params", "nearest_snapshots", "plot_mixtures"]

#: Episodes of the SPALP paper's "different sampling behaviours" figure.
PAPER_MIXTURE_EPISODES = (250, 3000, 6000)
#: Mahalanobis radius of the drawn ellipses.
N_SIGMA = 2.0


def nearest_snapshots(
    mixtures: Mixtures, episodes: Sequence[float] | None
) -> list[tuple[MixtureSnapshot, float | None]]:
    """The fits to draw: ``(snapshot, requested episode or None when it is the fit's own)``.

    ``episodes=None``: the first, middle and last fit; otherwise the fit nearest each requested
    episode (:meth:`spalp.records.Mixtures.nearest`). A fit chosen twice is drawn once.
    """
    snaps = mixtures.snapshots
    if not snaps:
        raise ValueError("no fit yet (the teacher is still in its bootstrap)")
    if episodes is None:
        picked = [(snaps[i], None) for i in (0, (len(snaps) - 1) // 2, len(snaps) - 1)]
    else:
        req = np.asarray(list(episodes), dtype=np.float64)
        if req.ndim != 1 or req.size == 0 or not np.isfinite(req).all():
            raise ValueError(f"episodes must be a non-empty list of numbers, got {episodes!r}")
        picked = [(mixtures.nearest(e), float(e)) for e in req]
    out: dict[int, tuple[MixtureSnapshot, float | None]] = {}
    for snap, e in picked:
        out.setdefault(snap.episode, (snap, None if e == snap.episode else e))
    return list(out.values())


def ellipse_params(cov: np.ndarray, n_sigma: float) -> tuple[float, float, float]:
    """Width, height and angle (degrees) of the ``n_sigma`` ellipse of a (2, 2) covariance."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    vals = np.maximum(vals, 0.0)
    angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))  # eigh sorts ascending: major last
    return 2 * n_sigma * math.sqrt(vals[1]), 2 * n_sigma * math.sqrt(vals[0]), angle


class _Plane:
    """The plane a panel shows: two task dimensions, or (d = 1) the task and the ALP.

    ``cols``: the two columns of ``X`` / the means drawn; ``offset``, ``scale``: (2,) unit-cube
    to display coordinates (``offset + scale * u``; the ALP column is shown as it is).
    """

    def __init__(self, space: TaskSpace, dims: Sequence[int] | None):
        d = space.dim
        width = space.high - space.low
        if d == 1:
            self.cols = [0, 1]
            self.offset, self.scale = np.array([space.low[0], 0.0]), np.array([width[0], 1.0])
            self.labels = [_axis_label(space, 0), "ALP (as the teacher saw it)"]
            self.note = " — tasks against their ALP (d = 1)"
            return
        cols = [0, 1] if dims is None else [int(i) for i in dims]
        if len(cols) != 2 or len(set(cols)) != 2 or not all(0 <= i < d for i in cols):
            raise ValueError(f"dims must be two different task dimensions in [0, {d}), got {dims}")
        self.cols = cols
        self.offset, self.scale = space.low[cols], width[cols]
        self.labels = [_axis_label(space, i) for i in cols]
        self.note = f" — projected on dimensions {cols[0]}, {cols[1]} of {d}" if d > 2 else ""

    def points(self, unit: np.ndarray) -> np.ndarray:
        """(n, 2) display coordinates of rows of ``X`` or of the means."""
        return self.offset + self.scale * unit[:, self.cols]

    def covariance(self, cov: np.ndarray) -> np.ndarray:
        """(2, 2) display covariance of a (d + 1, d + 1) unit-cube one: ``S C S``."""
        return cov[np.ix_(self.cols, self.cols)] * np.outer(self.scale, self.scale)


def _axis_label(space: TaskSpace, i: int) -> str:
    return f"{space.names[i]}  (task units, [{space.low[i]:.3g}, {space.high[i]:.3g}])"


def _read(record: RunRecord | TeacherRecord) -> Mixtures:
    what = MIXTURES if isinstance(record, RunRecord) else "fit records"
    mixtures = record.mixtures()
    if mixtures is None:
        raise ValueError(f"{record.title}: no {what} ({_why_no_fit(record)})")
    if not mixtures.snapshots:
        raise ValueError(f"{record.title}: no fit in {what} ({_why_no_fit(record)})")
    return mixtures


def plot_mixtures(
    run: SourceLike,
    out_png: PathLike,
    episodes: Sequence[float] | None = None,
    *,
    dims: Sequence[int] | None = None,
) -> Path:
    """The teacher's mixtures at up to three fits: the fit window coloured by ALP, the Gaussians
    as 2-sigma ellipses (the paper's "different sampling behaviours").

    Each panel shows one fit's window of tasks in task units (axes named after the task space),
    coloured by the ALP the teacher fitted (one scale for all panels), and each Gaussian's
    marginal as the ellipse of Mahalanobis radius 2 (thicker for a higher mean ALP). ``episodes``:
    draw the fits nearest these episodes (default: the first, middle and last fit; the paper
    showed 250, 3000, 6000). ``dims``: the two task dimensions shown when d >= 2 (default the
    first two; the others are marginalised); with d = 1 the panels show the task against the ALP.
    ``run``: a run directory or record, a live teacher or its saved state file (a loaded
    teacher holds only its last fit's window and mixture). ``ValueError`` for a run without fits.
    """
    record = as_source(run)
    mixtures = _read(record)
    plane = _Plane(mixtures.task_space, dims)
    chosen = nearest_snapshots(mixtures, episodes)
    alp_max = max((float(np.nanmax(s.X[:, -1])) for s, _ in chosen if s.X.size), default=1.0)
    plt = pyplot()
    from matplotlib.colors import Normalize

    norm, cmap = Normalize(0.0, alp_max if alp_max > 0 else 1.0), plt.get_cmap("YlOrRd")
    fig, axes = plt.subplots(
        1, len(chosen), figsize=(4.8 * len(chosen) + 1.0, 4.6), squeeze=False, layout="constrained"
    )
    for ax, (snap, requested) in zip(axes[0], chosen, strict=True):
        _panel(ax, snap, plane, norm, cmap)
        note = "" if requested is None else f"\n(nearest fit to episode {requested:g})"
        k = 0 if snap.weights is None else snap.weights.size
        ax.set_title(f"fit at episode {snap.episode} (k = {k}){note}", fontsize="medium")
    _limits(axes[0], plane, mixtures.task_space, alp_max)
    fig.colorbar(
        plt.cm.ScalarMappable(norm=norm, cmap=cmap),
        ax=axes[0].tolist(),
        label="ALP of the sample (as the teacher saw it)",
    )
    fig.suptitle(
        f"Teacher mixtures (2-sigma ellipses of the Gaussians){plane.note}\n{record.title}"
    )
    return save(fig, out_png)


def _panel(ax: Any, snap: MixtureSnapshot, plane: _Plane, norm: Any, cmap: Any) -> None:
    """One fit: its window's samples (high ALP on top) and its Gaussians' ellipses."""
    from matplotlib.patches import Ellipse

    order = np.argsort(snap.X[:, -1])
    xy = plane.points(snap.X[order])
    # A thin grey edge keeps the pale low-ALP dots visible on white.
    ax.scatter(
        xy[:, 0],
        xy[:, 1],
        c=snap.X[order, -1],
        cmap=cmap,
        norm=norm,
        s=10,
        edgecolors="0.55",
        linewidths=0.25,
    )
    if snap.means is None or snap.covariances is None:
        ax.text(
            0.5,
            0.95,
            "no usable mixture at this fit",
            transform=ax.transAxes,
            ha="center",
            va="top",
            fontsize="small",
        )
        ax.set_xlabel(plane.labels[0])
        ax.set_ylabel(plane.labels[1])
        return
    alp = np.maximum(snap.means[:, -1], 0.0)
    widths = alp / alp.max() if alp.max() > 0 else np.ones_like(alp)
    for centre, cov, w in zip(plane.points(snap.means), snap.covariances, widths, strict=True):
        wid, hei, ang = ellipse_params(plane.covariance(cov), N_SIGMA)
        ax.add_patch(
            Ellipse(
                tuple(centre), wid, hei, angle=ang, fill=False, color="tab:blue", lw=0.8 + 1.7 * w
            )
        )
    ax.set_xlabel(plane.labels[0])
    ax.set_ylabel(plane.labels[1])


def _limits(axes: Sequence[Any], plane: _Plane, space: TaskSpace, alp_max: float) -> None:
    """The task box on the task axes; for d = 1 the ALP axis from 0 to a little above the max."""
    for ax in axes:
        ax.set_xlim(plane.offset[0], plane.offset[0] + plane.scale[0])
        if space.dim == 1:
            ax.set_ylim(-0.05 * alp_max, 1.15 * alp_max if alp_max > 0 else 1.0)
        else:
            ax.set_ylim(plane.offset[1], plane.offset[1] + plane.scale[1])
        ax.grid(alpha=0.3)
