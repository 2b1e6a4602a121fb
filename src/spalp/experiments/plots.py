"""PNG figures from run and sweep directories (``spalp plot RUN_OR_SWEEP_DIR``).

A *run directory* holds ``config.json`` and usually ``summary.json``, ``curve.csv`` (columns
``episode,mastered``, toy runs) or ``eval.csv`` (``step,mastered,...``, RL runs), ``fits.csv``
(one row per teacher fit) and ``mixtures.npz`` (the mixture and its fit window at every fit).
A *sweep directory* holds ``sweep.json`` and run directories at any depth; they are found by
their ``summary.json``.
A *training run* (``spalp train``, :mod:`spalp.rl.train`) holds ``run.json``, ``evaluation.csv``
and ``checkpoints/teacher_<step>.npz``, and ``mixtures.npz`` when
:class:`spalp.rl.callbacks.MixtureSnapshotCallback` recorded the fits; a folder with training runs
below it (``runs/walker/``) is plotted as one group.

Figures:

* :func:`plot_curves`: % mastered against episodes (or steps), mean +- standard error over seeds
  per teacher label, one panel per environment label.
* :func:`plot_alpha`: SPALP's alpha over episodes (log scale) with the periods where the squashing
  was off shaded, and the fit window's mean reward against the bound ``r_b`` (the paper's
  "Evolution of alpha").
* :func:`plot_mixtures`: the fit window's tasks coloured by ALP and the mixture's Gaussians as
  2-sigma ellipses, at three fits (the paper's "Different sampling behaviors").
* :func:`plot_squash` and :func:`plot_squash_alp`: the squashing function ``f_a`` (paper Figs. 3
  and 1).
* :func:`plot_eval_curve`, :func:`plot_test_tasks`, :func:`plot_training_mixtures`,
  :func:`plot_training_alpha`: the same for training runs (evaluation curves against env steps,
  the walker's test tasks over the task space, mixtures from snapshots or checkpoints, alpha).
* :func:`plot_dir`: all applicable figures of a run, training run or sweep directory.

matplotlib (the ``plot`` extra) is imported lazily inside the functions, with the Agg backend.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import sys
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spalp.teachers.spalp import squash

__all__ = [
    "PAPER_MIXTURE_EPISODES",
    "Run",
    "TrainingRun",
    "add_plot_parser",
    "checkpoint_teachers",
    "find_runs",
    "find_training_runs",
    "fit_window",
    "is_run_dir",
    "is_sweep_dir",
    "is_training_run_dir",
    "load_run",
    "load_training_run",
    "mixtures_from_checkpoints",
    "plot_alpha",
    "plot_curves",
    "plot_dir",
    "plot_eval_curve",
    "plot_mixtures",
    "plot_squash",
    "plot_squash_alp",
    "plot_test_tasks",
    "plot_training_alpha",
    "plot_training_mixtures",
    "snapshot_arrays",
]

PathLike = str | os.PathLike[str]

#: Default bound shown by :func:`plot_alpha` when the config does not name one (SPALP's default).
DEFAULT_REWARD_BOUND = -0.4
#: Dots per inch of every PNG written.
DPI = 120


# ---------------------------------------------------------------------------- reading runs
@dataclass
class Run:
    """What the plots need from one run directory.

    Attributes
    ----------
    path: the run directory.
    config: the parsed ``config.json`` (empty dict when absent).
    summary: the parsed ``summary.json`` (empty dict when absent).
    env_label, teacher_label: the strings plots show (``config["labels"]`` or derived).
    seed: the run's seed (``-1`` when unknown).
    x: (n,) episodes (``curve.csv``) or environment steps (``eval.csv``) of the curve rows.
    mastered: (n,) percent mastered at ``x``.
    x_name: ``"episodes"`` or ``"environment steps"``.
    """

    path: Path
    config: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    env_label: str = ""
    teacher_label: str = ""
    seed: int = -1
    x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mastered: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x_name: str = "episodes"

    @property
    def title(self) -> str:
        """``"<env label> | <teacher label> | seed <k>"``."""
        return f"{self.env_label} | {self.teacher_label} | seed {self.seed}"


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path} must hold a JSON object, got {type(data).__name__}")
    return data


def _to_float(text: str) -> float:
    t = text.strip()
    low = t.lower()
    if low in ("true", "false"):
        return 1.0 if low == "true" else 0.0
    if t == "":
        return math.nan
    return float(t)  # float() reads "inf", "-inf" and "nan" too


def _read_csv(path: Path, required: Sequence[str] = ()) -> dict[str, np.ndarray]:
    """Numeric columns of a CSV file with a header row, as float64 arrays of shape (n_rows,)."""
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path} is empty (expected a header row)")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise ValueError(
            f"{path} lacks column(s) {', '.join(missing)}; it has: {', '.join(header)}"
        )
    cols: dict[str, list[float]] = {h: [] for h in header}
    for line_no, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(header):
            raise ValueError(
                f"{path} line {line_no} has {len(row)} fields, the header has {len(header)}"
            )
        for h, v in zip(header, row, strict=True):
            try:
                cols[h].append(_to_float(v))
            except ValueError:
                cols[h].append(math.nan)  # non-numeric column (e.g. a note): not plotted
    return {h: np.asarray(v, dtype=np.float64) for h, v in cols.items()}


def is_run_dir(path: PathLike) -> bool:
    """Whether ``path`` is a run directory (it has ``summary.json``, or ``config.json`` and a
    curve file, as a run still in progress does)."""
    p = Path(path)
    if not p.is_dir():
        return False
    if (p / "summary.json").is_file():
        return True
    return (p / "config.json").is_file() and (
        (p / "curve.csv").is_file() or (p / "eval.csv").is_file()
    )


def find_runs(path: PathLike) -> list[Path]:
    """Run directories with ``summary.json`` at any depth below ``path``, sorted."""
    p = Path(path)
    return sorted(s.parent for s in p.rglob("summary.json") if s.is_file())


def is_sweep_dir(path: PathLike) -> bool:
    """Whether ``path`` is a sweep directory: it has ``sweep.json`` or run directories below it."""
    p = Path(path)
    if not p.is_dir() or is_run_dir(p):
        return False
    return (p / "sweep.json").is_file() or bool(find_runs(p))


def _derive_teacher_label(teacher: dict[str, Any]) -> str:
    name = str(teacher.get("name", "teacher"))
    rb = (teacher.get("options") or {}).get("reward_bound")
    return f"{name}(rb={rb})" if rb is not None and name == "spalp" else name


def load_run(path: PathLike) -> Run:
    """Read one run directory (config, summary and the % mastered curve).

    Raises ``ValueError`` if ``path`` is not a run directory. A run without a curve file gets
    empty ``x`` and ``mastered`` arrays.
    """
    p = Path(path)
    if not is_run_dir(p):
        raise ValueError(
            f"{p} is not a run directory: expected summary.json, or config.json with curve.csv "
            "or eval.csv"
        )
    config = _read_json(p / "config.json") if (p / "config.json").is_file() else {}
    summary = _read_json(p / "summary.json") if (p / "summary.json").is_file() else {}
    labels = config.get("labels") or {}
    env_label = str(labels.get("env") or config.get("kind") or p.parent.parent.name or "env")
    teacher_label = str(labels.get("teacher") or _derive_teacher_label(config.get("teacher", {})))
    seed_raw = config.get("seed", summary.get("seed", -1))
    try:
        seed = int(seed_raw)
    except (TypeError, ValueError):
        seed = -1
    run = Run(path=p, config=config, summary=summary, env_label=env_label,
              teacher_label=teacher_label, seed=seed)
    if (p / "curve.csv").is_file():
        cols = _read_csv(p / "curve.csv", ("episode", "mastered"))
        run.x, run.mastered, run.x_name = cols["episode"], cols["mastered"], "episodes"
    elif (p / "eval.csv").is_file():
        cols = _read_csv(p / "eval.csv", ("step", "mastered"))
        run.x, run.mastered, run.x_name = cols["step"], cols["mastered"], "environment steps"
    return run


# ---------------------------------------------------------------------------- matplotlib
def _pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend; a clear error when the extra is missing."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "plotting needs matplotlib: pip install 'spalp-rl[plot]'"
        ) from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, out_png: PathLike) -> Path:
    out = Path(out_png)
    if out.suffix.lower() != ".png":
        raise ValueError(f"figures are written as PNG: out_png must end in .png, got {out}")
    out.parent.mkdir(parents=True, exist_ok=True)
    plt = _pyplot()
    try:
        fig.savefig(out, dpi=DPI, bbox_inches="tight")
    finally:
        plt.close(fig)
    return out


def _colours(n: int) -> list[Any]:
    plt = _pyplot()
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
    return [cmap(i % cmap.N) for i in range(n)]


# ---------------------------------------------------------------------------- curves
def _mean_se(curves: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, ...]:
    """Mean, standard error and seed count at every x of the union of the seeds' x values.

    A seed contributes only where it has a row, so a shorter (unfinished) seed ends early
    instead of truncating the others; the standard error is 0 where only one seed has a row.
    """
    xs = np.unique(np.concatenate([x for x, _ in curves]))
    table = np.full((len(curves), xs.size), np.nan)
    for i, (x, y) in enumerate(curves):
        table[i, np.searchsorted(xs, x)] = y
    n = np.sum(np.isfinite(table), axis=0)
    keep = n > 0
    xs, table, n = xs[keep], table[:, keep], n[keep]
    mean = np.nanmean(table, axis=0)
    se = np.zeros_like(mean)
    many = n > 1
    if np.any(many):
        se[many] = np.nanstd(table[:, many], axis=0, ddof=1) / np.sqrt(n[many])
    return xs, mean, se, n


def plot_curves(runs: Iterable[PathLike | Run], out_png: PathLike) -> Path:
    """% mastered against episodes: mean with a standard-error band per teacher label.

    ``runs`` are run directories or :class:`Run` objects; they are grouped by environment label
    (one panel each, in a grid) and teacher label (one line each, mean over seeds, band = +- one
    standard error over seeds). Colours follow the teacher label across panels.
    Returns the PNG path. Raises ``ValueError`` if no run has a curve.
    """
    loaded = [r if isinstance(r, Run) else load_run(r) for r in runs]
    with_curve = [r for r in loaded if r.x.size]
    if not with_curve:
        raise ValueError("plot_curves: none of the runs has a curve.csv or eval.csv with rows")
    envs: dict[str, dict[str, list[Run]]] = {}
    teachers: list[str] = []
    for r in with_curve:
        envs.setdefault(r.env_label, {}).setdefault(r.teacher_label, []).append(r)
        if r.teacher_label not in teachers:
            teachers.append(r.teacher_label)
    colour = dict(zip(teachers, _colours(len(teachers)), strict=True))

    plt = _pyplot()
    n = len(envs)
    ncols = min(n, 3)
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.2 * ncols, 3.9 * nrows), squeeze=False)
    for ax, (env, by_teacher) in zip(axes.flat, envs.items(), strict=False):
        x_names = set()
        for teacher, group in by_teacher.items():
            xs, mean, se, counts = _mean_se([(r.x, r.mastered) for r in group])
            x_names.update(r.x_name for r in group)
            c = colour[teacher]
            ax.plot(xs, mean, color=c, lw=1.8, label=f"{teacher} (n={int(counts.max())})")
            ax.fill_between(xs, mean - se, mean + se, color=c, alpha=0.2, lw=0)
        ax.set_title(env)
        ax.set_xlabel(" / ".join(sorted(x_names)))
        ax.set_ylabel("mastered (%)")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", loc="best")
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    fig.suptitle("% mastered: mean ± standard error over seeds (n = number of seeds)")
    fig.tight_layout()
    return _save(fig, out_png)


# ---------------------------------------------------------------------------- alpha
def _reward_bound(run: Run) -> float:
    opts = (run.config.get("teacher") or {}).get("options") or {}
    try:
        return float(opts.get("reward_bound", DEFAULT_REWARD_BOUND))
    except (TypeError, ValueError):
        return DEFAULT_REWARD_BOUND


def _read_spalp_fits(run_dir: Path) -> dict[str, np.ndarray]:
    path = run_dir / "fits.csv"
    if not path.is_file():
        raise ValueError(f"{run_dir} has no fits.csv (random-teacher runs have none)")
    fits = _read_csv(path, ("episode",))
    missing = [c for c in ("alpha", "regularized", "mean_reward") if c not in fits]
    if missing:
        raise ValueError(
            f"{path} has no {', '.join(missing)} column(s): alpha plots need a SPALP run"
        )
    if fits["episode"].size == 0:
        raise ValueError(f"{path} has no fit rows yet")
    return fits


def _off_spans(episodes: np.ndarray, off: np.ndarray, end: float) -> list[tuple[float, float]]:
    """Episode intervals ``[start, stop)`` where the squashing was off.

    Fit ``i`` decides for the episodes from ``episodes[i]`` to the next fit (or ``end``).
    """
    stops = np.append(episodes[1:], max(end, episodes[-1]))
    spans: list[tuple[float, float]] = []
    for e0, e1, o in zip(episodes, stops, off, strict=True):
        if not o:
            continue
        if spans and spans[-1][1] == e0:
            spans[-1] = (spans[-1][0], e1)
        else:
            spans.append((float(e0), float(e1)))
    return spans


def plot_alpha(run_dir: PathLike, out_png: PathLike) -> Path:
    """SPALP's alpha over episodes, with the squashing's off periods shaded.

    Top panel: alpha in force after each fit (log scale; a step function since alpha changes only
    at fits). While the squashing is off alpha is not updated: the last solved alpha is drawn
    dotted as a plateau and the period is shaded grey (the paper's "Evolution of alpha").
    Bottom panel: the fit window's mean shifted reward (in [-1, 0], as SPALP sees it) against the
    bound ``r_b`` (dashed). Raises ``ValueError`` for a run without SPALP fits.
    """
    run = load_run(run_dir)
    fits = _read_spalp_fits(run.path)
    try:
        end = float(run.summary.get("episodes", math.nan))
    except (TypeError, ValueError):
        end = math.nan
    return _draw_alpha(fits, end, _reward_bound(run), run.title, out_png)


def _draw_alpha(
    fits: dict[str, np.ndarray], end: float, r_b: float, title: str, out_png: PathLike
) -> Path:
    """:func:`plot_alpha`'s figure from fit records (``episode``, ``alpha``, ``regularized``,
    ``mean_reward``: (n_fits,) arrays); ``end``: the run's last episode (nan: unknown)."""
    ep = fits["episode"]
    alpha = fits["alpha"]
    on = (fits["regularized"] > 0.5) & np.isfinite(alpha) & (alpha > 0)
    # Fit i's alpha holds until the next fit; extend the last step by one fit interval.
    gap = float(np.median(np.diff(ep))) if ep.size > 1 else 1.0
    if not end >= ep[-1]:  # also nan: no (usable) summary yet
        end = float(ep[-1] + gap)
    held = np.where(on, alpha, np.nan)
    # The last solved alpha, carried forward through the off periods (nan before the first).
    last = np.nan
    plateau = np.full_like(held, np.nan)
    for i in range(held.size):
        if on[i]:
            last = held[i]
        plateau[i] = last
    spans = _off_spans(ep, ~on, end)

    plt = _pyplot()
    fig, (ax_a, ax_r) = plt.subplots(2, 1, figsize=(8.5, 6.0), sharex=True,
                                     gridspec_kw={"height_ratios": [3, 2]})
    for ax in (ax_a, ax_r):
        for i, (s0, s1) in enumerate(spans):
            ax.axvspan(s0, s1, color="0.85", lw=0,
                       label="squashing off (plain ALP-GMM)" if i == 0 else None)
    x_steps = np.append(ep, end)
    if np.any(on):
        ax_a.step(x_steps, np.append(plateau, plateau[-1]), where="post", color="tab:blue",
                  lw=1.0, ls=":", label="alpha held while off")
        ax_a.step(x_steps, np.append(held, held[-1]), where="post", color="tab:blue", lw=1.8,
                  label="alpha (squashing on)")
        ax_a.plot(ep[on], alpha[on], "o", color="tab:blue", ms=2.5)
        ax_a.set_yscale("log")
        from matplotlib.ticker import FuncFormatter, NullFormatter

        # Plain numbers (0.45, 2, 100) instead of 4.5x10^-1; minor labels only within a decade.
        plain = FuncFormatter(lambda v, _pos: f"{v:.3g}")
        ax_a.yaxis.set_major_formatter(plain)
        a_on = alpha[on]
        narrow = float(a_on.max()) < 10.0 * float(a_on.min())
        ax_a.yaxis.set_minor_formatter(plain if narrow else NullFormatter())
        ax_a.set_ylabel("alpha (log scale; unitless)")
    else:
        ax_a.text(0.5, 0.5, "squashing never switched on:\nalpha = inf at every fit",
                  transform=ax_a.transAxes, ha="center", va="center")
        ax_a.set_ylabel("alpha")
        ax_a.set_yticks([])
    ax_a.set_title(f"Evolution of alpha — {title}\n"
                   f"{int(np.sum(on))} of {ep.size} fits squashed, r_b = {r_b:g}")
    ax_a.grid(alpha=0.3, which="both")
    ax_a.legend(fontsize="small", loc="best")

    ax_r.plot(ep, fits["mean_reward"], color="tab:green", lw=1.5, marker=".", ms=3,
              label="fit window mean reward")
    ax_r.axhline(r_b, color="tab:red", ls="--", lw=1.2, label=f"bound r_b = {r_b:g}")
    ax_r.set_ylabel("mean shifted reward\n(normalised, in [-1, 0])")
    ax_r.set_xlabel("episodes")
    ax_r.grid(alpha=0.3)
    ax_r.legend(fontsize="small", loc="best")
    fig.tight_layout()
    return _save(fig, out_png)


# ---------------------------------------------------------------------------- mixtures
def _nearest_fits(fit_episodes: np.ndarray, episodes: Sequence[float] | None) -> list[int]:
    """Indices of the fits nearest the requested episodes (first/middle/last when ``None``)."""
    n = fit_episodes.size
    if episodes is None:
        idx = [0, (n - 1) // 2, n - 1]
    else:
        req = np.asarray(list(episodes), dtype=np.float64)
        if req.ndim != 1 or req.size == 0 or not np.all(np.isfinite(req)):
            raise ValueError(f"episodes must be a non-empty list of numbers, got {episodes!r}")
        idx = [int(np.argmin(np.abs(fit_episodes - e))) for e in req]
    return list(dict.fromkeys(idx))  # drop repeats, keep order


def _requested_for(
    fit_episodes: np.ndarray, idx: Sequence[int], episodes: Sequence[float] | None
) -> dict[int, float]:
    """For each chosen fit index, the requested episode it stands for when it is not exact."""
    out: dict[int, float] = {}
    for e in [] if episodes is None else list(episodes):
        i = int(np.argmin(np.abs(fit_episodes - float(e))))
        if i in idx and i not in out and fit_episodes[i] != float(e):
            out[i] = float(e)
    return out


def _ellipse_params(cov: np.ndarray, n_sigma: float) -> tuple[float, float, float]:
    """Width, height and angle (degrees) of the ``n_sigma`` ellipse of a 2x2 covariance."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    vals = np.maximum(vals, 0.0)
    # eigh sorts ascending: the major axis is the last eigenvector.
    angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
    return 2 * n_sigma * math.sqrt(vals[1]), 2 * n_sigma * math.sqrt(vals[0]), angle


def plot_mixtures(
    run_dir: PathLike, out_png: PathLike, episodes: Sequence[float] | None = None
) -> Path:
    """The teacher's mixtures at up to three fits: samples coloured by ALP, 2-sigma ellipses.

    Each panel shows the fit window's tasks (axes in task units, mapped from the unit cube with
    ``task_low``/``task_high``), coloured by their ALP (yellow = low, red = high; one colour scale
    and colourbar for all panels), and each Gaussian's task marginal as the ellipse of
    Mahalanobis radius 2 (line width grows with the component's mean ALP). ``episodes``: the
    fits nearest these episodes are drawn (default ``None``: the first, middle and last fit; the
    paper used 250, 3000 and 6000). Tasks with d > 2 are projected on their first two
    dimensions (marginals); d = 1 raises ``ValueError``, as does a run without ``mixtures.npz``.
    """
    run = load_run(run_dir)
    path = run.path / "mixtures.npz"
    if not path.is_file():
        raise ValueError(f"{run.path} has no mixtures.npz (random-teacher runs have no mixture)")
    with np.load(path) as npz:
        data = {k: npz[k] for k in npz.files}
    return _draw_mixtures(data, episodes, run.config.get("task_names"), run.title, out_png,
                          source=path)


def _draw_mixtures(
    data: dict[str, np.ndarray],
    episodes: Sequence[float] | None,
    task_names: Sequence[str] | None,
    title: str,
    out_png: PathLike,
    *,
    source: PathLike,
    show_requested: bool = False,
) -> Path:
    """:func:`plot_mixtures`'s figure from snapshot arrays in the ``mixtures.npz`` layout.

    ``source`` names the data in error messages; ``show_requested`` adds to each panel's title
    the requested episode it stands for (when the nearest fit is elsewhere).
    """
    path = Path(source)
    if "fit_episodes" not in data:
        raise ValueError(f"{path} lacks fit_episodes")
    fit_eps = np.asarray(data["fit_episodes"], dtype=np.float64).reshape(-1)
    if fit_eps.size == 0:
        raise ValueError(f"{path} holds no fits yet")
    idx = _nearest_fits(fit_eps, episodes)
    for i in idx:
        for key in ("weights", "means", "covariances"):
            if f"fit{i}_{key}" not in data:
                raise ValueError(f"{path} lacks fit{i}_{key}")
    d = int(data[f"fit{idx[0]}_means"].shape[1]) - 1
    if d < 2:
        raise ValueError(
            f"plot_mixtures needs a task space of dimension >= 2; {path} has d = {d}"
        )
    low = np.asarray(data.get("task_low", np.zeros(d)), dtype=np.float64)[:2]
    high = np.asarray(data.get("task_high", np.ones(d)), dtype=np.float64)[:2]
    scale = high - low
    names = list(task_names or []) or [f"task dimension {j + 1}" for j in range(d)]
    if len(names) != d:
        names = [f"task dimension {j + 1}" for j in range(d)]

    alps = [data[f"fit{i}_X"][:, -1] for i in idx if f"fit{i}_X" in data]
    alp_max = max((float(np.nanmax(a)) for a in alps if a.size), default=1.0)
    if not alp_max > 0:
        alp_max = 1.0

    plt = _pyplot()
    from matplotlib.colors import Normalize
    from matplotlib.patches import Ellipse

    norm = Normalize(vmin=0.0, vmax=alp_max)
    cmap = plt.get_cmap("YlOrRd")
    fig, axes = plt.subplots(1, len(idx), figsize=(4.6 * len(idx) + 1.0, 4.6), squeeze=False,
                             layout="constrained")
    requested = _requested_for(fit_eps, idx, episodes) if show_requested else {}
    for ax, i in zip(axes[0], idx, strict=True):
        means = np.asarray(data[f"fit{i}_means"], dtype=np.float64)
        covs = np.asarray(data[f"fit{i}_covariances"], dtype=np.float64)
        if f"fit{i}_X" in data:
            X = np.asarray(data[f"fit{i}_X"], dtype=np.float64)
            order = np.argsort(X[:, -1])  # high ALP drawn last, on top
            ax.scatter(low[0] + scale[0] * X[order, 0], low[1] + scale[1] * X[order, 1],
                       c=X[order, -1], cmap=cmap, norm=norm, s=10, edgecolors="0.55",
                       linewidths=0.25)  # a thin edge keeps low-ALP (pale yellow) dots visible
        comp_alp = np.maximum(means[:, -1], 0.0)
        width_scale = comp_alp / comp_alp.max() if comp_alp.max() > 0 else np.ones_like(comp_alp)
        for m, c, w in zip(means, covs, width_scale, strict=True):
            # Map the task marginal from unit coordinates to task units: S cov S, S = diag(scale).
            cov2 = c[:2, :2] * np.outer(scale, scale)
            wid, hei, ang = _ellipse_params(cov2, 2.0)
            ax.add_patch(Ellipse((low[0] + scale[0] * m[0], low[1] + scale[1] * m[1]), wid, hei,
                                 angle=ang, fill=False, color="tab:blue", lw=0.8 + 1.7 * w))
        ax.set_xlim(low[0], high[0])
        ax.set_ylim(low[1], high[1])
        ax.set_xlabel(str(names[0]))
        ax.set_ylabel(str(names[1]))
        note = f"\n(nearest fit to episode {requested[i]:g})" if i in requested else ""
        ax.set_title(f"fit at episode {int(fit_eps[i])} (k = {means.shape[0]}){note}")
        ax.set_aspect("auto")
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=axes[0].tolist(), label="ALP of the sample (as the teacher saw it)")
    proj = f" — projected on the first two of {d} dimensions" if d > 2 else ""
    fig.suptitle(f"Teacher mixtures (2-sigma ellipses of the Gaussians){proj}\n{title}")
    return _save(fig, out_png)


# ---------------------------------------------------------------------------- squashing
def plot_squash(
    out_png: PathLike, alphas: Sequence[float] = (0.1, 0.25, 0.5, 1, 2, 10)
) -> Path:
    """The squashing function ``f_a(x) = -a (1 - exp(x / a))`` for several alphas (paper Fig. 3).

    x in [-1.5, 0.2] (normalised, shifted reward), one curve per alpha with its asymptote ``-a``
    dashed, the identity (alpha -> inf) dotted, and the relevant interval [-1, 0] shaded.
    """
    alphas = [float(a) for a in alphas]
    if not alphas or not all(a > 0 and math.isfinite(a) for a in alphas):
        raise ValueError(f"alphas must be a non-empty list of finite numbers > 0, got {alphas!r}")
    x = np.linspace(-1.5, 0.2, 400)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    ax.axvspan(-1.0, 0.0, color="0.93", lw=0, label="rewards' range [-1, 0]")
    for a, c in zip(alphas, _colours(len(alphas)), strict=True):
        ax.plot(x, squash(x, a), color=c, lw=1.8, label=f"alpha = {a:g}")
        ax.axhline(-a, color=c, ls="--", lw=0.9)
    ax.plot(x, x, color="k", ls=":", lw=1.4, label="identity (alpha = inf)")
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(-1.6, max(0.7, float(np.max(squash(x[-1:], min(alphas))))))
    ax.set_xlabel("shifted normalised reward x")
    ax.set_ylabel("f_alpha(x)")
    ax.set_title("Squashing function f_alpha(x) = -alpha (1 - exp(x / alpha))\n"
                 "dashed: the asymptotes -alpha")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="lower right")
    fig.tight_layout()
    return _save(fig, out_png)


def plot_squash_alp(
    out_png: PathLike,
    alpha: float = 0.5,
    pairs: Sequence[tuple[float, float]] = ((-0.9, -0.7), (-0.3, -0.1)),
) -> Path:
    """How squashing favours high rewards (paper Fig. 1): equal reward gaps, unequal ALPs.

    Left: ``f_alpha`` on [-1, 0] with each reward pair's gap on the x axis projected through the
    curve onto the y axis. Right: the pairs' ALP ``|r1 - r0|`` without and with squashing.
    ``pairs``: (reward, neighbour's reward) pairs in [-1, 0]; by default two gaps of 0.2, at low
    and high rewards.
    """
    a = float(alpha)
    if not (a > 0 and math.isfinite(a)):
        raise ValueError(f"alpha must be a finite number > 0, got {alpha!r}")
    pairs = [(float(r0), float(r1)) for r0, r1 in pairs]
    if not pairs or not all(-1 <= r <= 0 for p in pairs for r in p):
        raise ValueError(f"pairs must be (r0, r1) pairs of rewards in [-1, 0], got {pairs!r}")
    plt = _pyplot()
    fig, (ax, ax_b) = plt.subplots(1, 2, figsize=(11.0, 4.6),
                                   gridspec_kw={"width_ratios": [3, 2]})
    x = np.linspace(-1.0, 0.0, 300)
    ax.plot(x, x, color="k", ls=":", lw=1.2, label="no squashing (identity)")
    ax.plot(x, squash(x, a), color="tab:blue", lw=2.0, label=f"f_alpha, alpha = {a:g}")
    y_floor = -1.0  # room for the identity, whose gaps stay equal
    raw, sq = [], []
    colours = _colours(len(pairs) + 2)[2:]
    for (r0, r1), c in zip(pairs, colours, strict=True):
        f0, f1 = float(squash(r0, a)), float(squash(r1, a))
        raw.append(abs(r1 - r0))
        sq.append(abs(f1 - f0))
        for r, f in ((r0, f0), (r1, f1)):
            ax.plot([r, r], [y_floor - 0.05, f], color=c, lw=0.9, ls="--")
            ax.plot([-1.0, r], [f, f], color=c, lw=0.9, ls="--")
        ax.axvspan(min(r0, r1), max(r0, r1), ymax=0.06, color=c, alpha=0.6)
        ax.axhspan(min(f0, f1), max(f0, f1), xmax=0.04, color=c, alpha=0.6,
                   label=f"rewards {r0:g} -> {r1:g}: squashed gap {abs(f1 - f0):.3f}")
    ax.set_xlim(-1.0, 0.0)
    ax.set_ylim(y_floor - 0.05, 0.02)
    ax.set_xlabel("shifted normalised reward r")
    ax.set_ylabel("squashed reward f_alpha(r)")
    ax.set_title("Same reward gap, larger squashed gap at high rewards")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="upper left")

    pos = np.arange(len(pairs))
    ax_b.bar(pos - 0.18, raw, width=0.36, color="0.6", label="ALP without squashing")
    ax_b.bar(pos + 0.18, sq, width=0.36, color=colours, label=f"ALP with f_alpha (alpha={a:g})")
    ax_b.set_xticks(pos, [f"{r0:g} -> {r1:g}" for r0, r1 in pairs])
    ax_b.set_xlabel("reward pair (reward -> neighbour's reward)")
    ax_b.set_ylabel("ALP = |difference|")
    ax_b.set_title("ALP of each pair")
    ax_b.set_ylim(0, 1.3 * max(*raw, *sq))
    ax_b.grid(alpha=0.3, axis="y")
    ax_b.legend(fontsize="small", loc="upper center")
    fig.tight_layout()
    return _save(fig, out_png)


# ---------------------------------------------------------------------------- training runs
#: Files that make a directory a ``spalp train`` run (see :mod:`spalp.rl.train`).
TRAIN_RUN_FILE = "run.json"
TRAIN_EVAL_FILE = "evaluation.csv"
TRAIN_CKPT_DIR = "checkpoints"
#: Episodes of the paper's sampling-behaviour figure, the default of :func:`plot_training_mixtures`.
PAPER_MIXTURE_EPISODES = (250, 3000, 6000)
_CKPT_TEACHER = re.compile(r"teacher_(\d+)\.npz")


@dataclass
class TrainingRun:
    """What the plots need from one ``spalp train`` run directory.

    Attributes
    ----------
    path: the run directory.
    info: the parsed ``run.json``.
    env: the training profile's name (``"stump-tracks"``, ``"ball-catching"``).
    teacher_label: ``"random"``, ``"alp-gmm"``, ``"spalp(rb=-0.1)"``, ...
    seed: the run's seed (``-1`` when unknown).
    evaluation: ``evaluation.csv``'s columns as float64 ``(n_rows,)`` arrays (empty without it).
    """

    path: Path
    info: dict[str, Any] = field(default_factory=dict)
    env: str = ""
    teacher_label: str = ""
    seed: int = -1
    evaluation: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def title(self) -> str:
        """``"<env> | <teacher label> | seed <k>"``."""
        return f"{self.env} | {self.teacher_label} | seed {self.seed}"

    @property
    def steps(self) -> np.ndarray:
        """(n_rows,) environment steps of the evaluation rows."""
        return self.evaluation.get("step", np.zeros(0))

    @property
    def metric(self) -> str:
        """``"mastery"`` (``percent_mastered`` column), ``"rates"`` (``catch_rate_*``, ...) or
        ``""`` (no evaluation rows yet)."""
        if "percent_mastered" in self.evaluation:
            return "mastery"
        if self.rate_columns:
            return "rates"
        return ""

    @property
    def rate_columns(self) -> list[str]:
        """Success-rate columns (``<rate name>_<test set>``, in percent), e.g.
        ``catch_rate_target``, ``catch_rate_uniform``."""
        return [c for c in self.evaluation if "_rate_" in c]


def is_training_run_dir(path: PathLike) -> bool:
    """Whether ``path`` is a ``spalp train`` run directory (``run.json`` and ``evaluation.csv``)."""
    p = Path(path)
    return (p / TRAIN_RUN_FILE).is_file() and (p / TRAIN_EVAL_FILE).is_file()


def find_training_runs(path: PathLike) -> list[Path]:
    """Directories holding a ``run.json`` at any depth below ``path`` (itself included), sorted.

    Runs that have not written ``evaluation.csv`` yet are included: :func:`plot_dir` reports them
    as skipped instead of silently leaving them out.
    """
    p = Path(path)
    return sorted(r.parent for r in p.rglob(TRAIN_RUN_FILE) if r.is_file())


def load_training_run(path: PathLike) -> TrainingRun:
    """Read ``run.json`` and (when present) ``evaluation.csv`` of a ``spalp train`` run.

    Raises ``ValueError`` when ``path`` has no ``run.json``.
    """
    p = Path(path)
    if not (p / TRAIN_RUN_FILE).is_file():
        raise ValueError(f"{p} is not a training run directory: it has no {TRAIN_RUN_FILE}")
    info = _read_json(p / TRAIN_RUN_FILE)
    teacher = {"name": info.get("teacher", "teacher"), "options": info.get("teacher_options")}
    try:
        seed = int(info.get("seed", -1))
    except (TypeError, ValueError):
        seed = -1
    evaluation: dict[str, np.ndarray] = {}
    if (p / TRAIN_EVAL_FILE).is_file():
        evaluation = _read_csv(p / TRAIN_EVAL_FILE, ("step",))
    return TrainingRun(path=p, info=info, env=str(info.get("env") or p.parent.name),
                       teacher_label=_derive_teacher_label(teacher), seed=seed,
                       evaluation=evaluation)


def plot_eval_curve(runs: Iterable[PathLike | TrainingRun], out_png: PathLike) -> Path:
    """Evaluation curves of training runs against environment steps.

    One panel per training profile (env): % of test tasks mastered (walker), or the success
    rates per test set (ball catching: ``catch_rate_target`` solid, ``catch_rate_uniform``
    dashed; in percent). One line per teacher label: the mean over the runs (seeds) sharing it,
    with a band of +- one standard error where several seeds have a row. Raises ``ValueError``
    if no run has an evaluation row.
    """
    loaded = [r if isinstance(r, TrainingRun) else load_training_run(r) for r in runs]
    with_rows = [r for r in loaded if r.steps.size and r.metric]
    if not with_rows:
        raise ValueError("plot_eval_curve: none of the runs has evaluation.csv rows yet")
    envs: dict[str, dict[str, list[TrainingRun]]] = {}
    labels: list[str] = []
    for r in with_rows:
        envs.setdefault(r.env, {}).setdefault(r.teacher_label, []).append(r)
        if r.teacher_label not in labels:
            labels.append(r.teacher_label)
    colour = dict(zip(labels, _colours(len(labels)), strict=True))
    styles = ["-", "--", ":", "-."]

    plt = _pyplot()
    n = len(envs)
    fig, axes = plt.subplots(1, n, figsize=(6.0 * n, 4.3), squeeze=False)
    for ax, (env, by_label) in zip(axes[0], envs.items(), strict=True):
        ylabel = "test tasks mastered (%)"
        for label, group in by_label.items():
            metric = group[0].metric
            cols = ["percent_mastered"] if metric == "mastery" else group[0].rate_columns
            if metric != "mastery":
                ylabel = "success rate (%)"
            for j, col in enumerate(cols):
                curves = [(r.steps, r.evaluation[col]) for r in group if col in r.evaluation]
                xs, mean, se, counts = _mean_se(curves)
                name = label if metric == "mastery" else f"{label}: {col}"
                ax.plot(xs, mean, color=colour[label], ls=styles[j % len(styles)], lw=1.8,
                        marker="o", ms=3, label=f"{name} (n={int(counts.max())})")
                ax.fill_between(xs, mean - se, mean + se, color=colour[label], alpha=0.2, lw=0)
        ax.set_title(env)
        ax.set_xlabel("environment steps")
        ax.set_ylabel(ylabel)
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", loc="best")
    fig.suptitle("Test-set evaluation: mean ± standard error over seeds (n = number of seeds)")
    fig.tight_layout()
    return _save(fig, out_png)


def _mastery_settings(run: TrainingRun) -> tuple[np.ndarray, list[str], float, tuple[float, ...]]:
    """Test tasks (n, d) in task units, task names, mastery threshold and return range."""
    from spalp.rl.evaluation import load_test_set
    from spalp.rl.profiles import get_profile

    profile = get_profile(run.env)
    tasks, meta = load_test_set(profile.test_set)
    cfg = (run.info.get("resolved_config") or {}).get("evaluation") or {}
    n = cfg.get("n_tasks")
    if n is not None:
        tasks = tasks[: int(n)]
    threshold = cfg.get("threshold")
    threshold = profile.mastery_threshold if threshold is None else float(threshold)
    names = list((meta.get("task_space") or {}).get("names") or profile.task_space.names)
    return tasks, names, float(threshold), tuple(float(v) for v in profile.reward_range)


def plot_test_tasks(runs: Iterable[PathLike | TrainingRun], out_png: PathLike) -> Path:
    """The walker's test tasks over the 2-D task space at each run's last evaluation.

    One panel per run: each test task at its (``stump_height``, ``obstacle_spacing``) coordinates,
    coloured by its return (one colour scale over the profile's return range for all panels; the
    threshold is marked on the colour bar), drawn as a black-edged circle when mastered
    (return > threshold) and as a cross when not.
    Raises ``ValueError`` when no run has a mastery evaluation row, or the task space is not 2-D.
    """
    loaded = [r if isinstance(r, TrainingRun) else load_training_run(r) for r in runs]
    usable = [r for r in loaded if r.metric == "mastery" and r.steps.size]
    if not usable:
        raise ValueError("plot_test_tasks: no run has a % mastered evaluation row yet")
    panels = []
    for r in usable:
        tasks, names, threshold, reward_range = _mastery_settings(r)
        if tasks.shape[1] != 2:
            raise ValueError(
                f"plot_test_tasks needs a 2-D task space; {r.path} has d = {tasks.shape[1]}"
            )
        cols = [f"return_{i:02d}" for i in range(len(tasks))]
        missing = [c for c in cols if c not in r.evaluation]
        if missing:
            raise ValueError(
                f"{r.path / TRAIN_EVAL_FILE} lacks {', '.join(missing[:3])}"
                f"{' ...' if len(missing) > 3 else ''} for its {len(tasks)} test tasks"
            )
        returns = np.array([r.evaluation[c][-1] for c in cols])
        panels.append((r, tasks, names, threshold, reward_range, returns))

    plt = _pyplot()
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D

    lo = min(p[4][0] for p in panels)
    hi = max(p[4][1] for p in panels)
    thr = panels[0][3]
    norm = Normalize(vmin=min(lo, thr - 1.0), vmax=max(hi, thr + 1.0))
    cmap = plt.get_cmap("viridis")
    n = len(panels)
    ncols = min(n, 3)
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols + 1.0, 4.2 * nrows),
                             squeeze=False, layout="constrained")
    for ax, (r, tasks, names, threshold, _rr, returns) in zip(axes.flat, panels, strict=False):
        good = returns > threshold
        clipped = np.clip(returns, norm.vmin, norm.vmax)
        ax.scatter(tasks[good, 0], tasks[good, 1], c=clipped[good], cmap=cmap, norm=norm,
                   marker="o", s=70, edgecolors="k", linewidths=1.2)
        ax.scatter(tasks[~good, 0], tasks[~good, 1], c=clipped[~good], cmap=cmap, norm=norm,
                   marker="X", s=55, edgecolors="none")
        step = int(r.steps[-1])
        ax.set_title(f"{r.teacher_label} | seed {r.seed}\nstep {step}: "
                     f"{int(good.sum())}/{good.size} mastered (return > {threshold:g})",
                     fontsize="medium")
        ax.set_xlabel(str(names[0]))
        ax.set_ylabel(str(names[1]))
        ax.grid(alpha=0.3)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    bar = fig.colorbar(sm, ax=axes.ravel().tolist(), label="episode return (clipped to the range)")
    bar.ax.axhline(thr, color="k", lw=1.5)
    bar.ax.text(1.05, thr, " mastery", transform=bar.ax.get_yaxis_transform(), va="center",
                fontsize="x-small")
    fig.legend(handles=[
        Line2D([], [], marker="o", ls="", mfc="0.8", mec="k", mew=1.2, ms=8,
               label=f"mastered (return > {thr:g})"),
        Line2D([], [], marker="X", ls="", color="0.5", ms=8, label="not mastered"),
    ], loc="outside lower center", ncol=2, fontsize="small")
    fig.suptitle(f"Test tasks at the last evaluation — {panels[0][0].env}")
    return _save(fig, out_png)


def checkpoint_teachers(run_dir: PathLike) -> list[tuple[int, Path]]:
    """``(step, path)`` of the teacher checkpoints ``checkpoints/teacher_<step>.npz``, by step."""
    d = Path(run_dir) / TRAIN_CKPT_DIR
    if not d.is_dir():
        return []
    found = [(_CKPT_TEACHER.fullmatch(p.name), p) for p in d.iterdir()]
    return sorted((int(m.group(1)), p) for m, p in found if m)


def fit_window(teacher: Any, fit: dict[str, float]) -> np.ndarray:
    """The fit window of one of ``teacher.fits_``, rebuilt from the teacher's history.

    Rows ``[episode - fit_rate, episode)`` of ``history_.tasks`` (working coordinates) with the
    ALP the teacher fitted as last column: ``|r - r_nn|`` of the rewards as the teacher sees them,
    for SPALP on the squashed shifted rewards ``|f_a(r - 1) - f_a(r_nn - 1)|`` with that fit's
    ``alpha`` when that fit was ``regularized``. The history is append-only, so this equals what
    ``teacher.window_alps()`` returned at that fit, bit for bit. Returns float64 ``(w, d + 1)``.
    Raises ``ValueError`` if the fit lies beyond the history.
    """
    hist = teacher.history_
    e = int(fit["episode"])
    if not 0 < e <= hist.n:
        raise ValueError(f"fit at episode {e} is outside the teacher's history of {hist.n}")
    w = slice(max(0, e - int(teacher.fit_rate)), e)
    r, nn = hist.rewards[w], hist.nn_rewards[w]
    a = float(fit.get("alpha", math.inf))
    if fit.get("regularized", 0.0) and math.isfinite(a):
        alps = np.abs(squash(r - 1.0, a) - squash(nn - 1.0, a))
    else:  # as the teachers do: no shift when unsquashed (|(r-1) - (nn-1)| may differ by 1 ulp)
        alps = np.abs(r - nn)
    return np.column_stack([hist.tasks[w], alps])


def _to_unit_mixture(teacher: Any, X: np.ndarray, means: np.ndarray,
                     covs: np.ndarray) -> tuple[np.ndarray, ...]:
    """Working coordinates -> unit cube (only needed with ``normalize_tasks=False``)."""
    if getattr(teacher, "normalize_tasks", True):
        return X, means, covs
    d = teacher.task_space.dim
    low, scale = teacher.task_space.low, teacher.task_space.high - teacher.task_space.low
    s = np.append(1.0 / scale, 1.0)
    X, means = X.copy(), means.copy()
    X[:, :d] = (X[:, :d] - low) / scale
    means[:, :d] = (means[:, :d] - low) / scale
    return X, means, covs * np.outer(s, s)


def snapshot_arrays(teacher: Any, snapshots: dict[str, np.ndarray], i: int) -> None:
    """Store ``teacher``'s last fit as snapshot ``i`` of the ``mixtures.npz`` layout.

    Adds ``fit{i}_weights`` (k,), ``fit{i}_means`` (k, d + 1), ``fit{i}_covariances``
    (k, d + 1, d + 1) (unit-cube task coordinates, ALP last) and ``fit{i}_X`` (w, d + 1): the fit
    window (:func:`fit_window`). The caller keeps ``fit_episodes``, ``task_low``, ``task_high``.
    """
    fit = teacher.fits_[-1]
    X = fit_window(teacher, fit)
    gmm = teacher.gmm_
    means, covs = np.asarray(gmm.means), np.asarray(gmm.covariances)
    X, means, covs = _to_unit_mixture(teacher, X, means, covs)
    snapshots[f"fit{i}_weights"] = np.asarray(gmm.weights, dtype=np.float64)
    snapshots[f"fit{i}_means"] = means
    snapshots[f"fit{i}_covariances"] = covs
    snapshots[f"fit{i}_X"] = X


def mixtures_from_checkpoints(run_dir: PathLike) -> dict[str, np.ndarray]:
    """Snapshots in the ``mixtures.npz`` layout rebuilt from the teacher checkpoints.

    Each checkpoint holds only its teacher's *last* fit's mixture, so there is one snapshot per
    checkpoint (checkpoints with the same last fit, or with no fit yet, add none); the fit window
    is rebuilt with :func:`fit_window`. Raises ``ValueError`` when there is no teacher checkpoint
    or no checkpoint has a fit yet.
    """
    from spalp.teachers import Teacher

    ckpts = checkpoint_teachers(run_dir)
    if not ckpts:
        raise ValueError(f"{run_dir} has no teacher checkpoints ({TRAIN_CKPT_DIR}/teacher_*.npz)")
    snapshots: dict[str, np.ndarray] = {}
    episodes: list[int] = []
    teacher: Any = None
    for _step, path in ckpts:
        teacher = Teacher.load(path)
        fits = getattr(teacher, "fits_", None)
        if fits is None:
            raise ValueError(f"the {teacher.name} teacher of {run_dir} fits no mixture")
        if not fits or getattr(teacher, "gmm_", None) is None:
            continue
        e = int(fits[-1]["episode"])
        if episodes and e == episodes[-1]:
            continue
        snapshot_arrays(teacher, snapshots, len(episodes))
        episodes.append(e)
    if not episodes:
        n = teacher.history_.n if hasattr(teacher, "history_") else 0
        first = getattr(teacher, "first_fit_at", "?")
        raise ValueError(
            f"{run_dir} has no teacher fit yet (still in the bootstrap: {n} episodes at the last "
            f"checkpoint, the first fit comes after episode {first})"
        )
    snapshots["fit_episodes"] = np.asarray(episodes, dtype=np.int64)
    snapshots["task_low"] = teacher.task_space.low
    snapshots["task_high"] = teacher.task_space.high
    return snapshots


def _task_names(run: TrainingRun) -> list[str] | None:
    try:
        from spalp.rl.profiles import get_profile

        return list(get_profile(run.env).task_space.names)
    except (ImportError, ValueError, KeyError):
        return None


def plot_training_mixtures(
    run: PathLike | TrainingRun,
    out_png: PathLike,
    episodes: Sequence[float] | None = PAPER_MIXTURE_EPISODES,
) -> Path:
    """The teacher's mixtures of a training run at the fits nearest ``episodes``.

    Source: ``mixtures.npz`` in the run directory (written by
    :class:`spalp.rl.callbacks.MixtureSnapshotCallback`: every fit), else the teacher checkpoints
    (:func:`mixtures_from_checkpoints`: the last fit before each checkpoint). ``episodes``
    defaults to the paper's 250, 3000 and 6000; the nearest available fit stands in for each
    (repeats are dropped), and the panel titles name the fit episode shown. Axes in task units
    named after the task space. Raises ``ValueError`` for a run without fits.
    """
    r = run if isinstance(run, TrainingRun) else load_training_run(run)
    path = r.path / "mixtures.npz"
    if path.is_file():
        with np.load(path) as npz:
            data = {k: npz[k] for k in npz.files}
        source = "mixtures.npz (every fit)"
        if np.asarray(data.get("fit_episodes", [])).size == 0:
            raise ValueError(f"{path} holds no fits yet (the teacher is still in its bootstrap)")
    else:
        data = mixtures_from_checkpoints(r.path)
        path = r.path / TRAIN_CKPT_DIR
        source = "teacher checkpoints (last fit before each)"
    return _draw_mixtures(data, episodes, _task_names(r), f"{r.title} — from {source}", out_png,
                          source=path, show_requested=True)


def plot_training_alpha(run: PathLike | TrainingRun, out_png: PathLike) -> Path:
    """SPALP's alpha over episodes (:func:`plot_alpha`'s figure) from the last teacher checkpoint's
    fit records. Raises ``ValueError`` for a non-SPALP teacher or one without fits."""
    from spalp.teachers import Teacher

    r = run if isinstance(run, TrainingRun) else load_training_run(run)
    ckpts = checkpoint_teachers(r.path)
    if not ckpts:
        raise ValueError(f"{r.path} has no teacher checkpoints ({TRAIN_CKPT_DIR}/teacher_*.npz)")
    teacher = Teacher.load(ckpts[-1][1])
    fits = getattr(teacher, "fits_", None)
    if fits is None or not hasattr(teacher, "reward_bound"):
        raise ValueError(f"{r.path}: alpha plots need a SPALP teacher, not {teacher.name!r}")
    if not fits:
        raise ValueError(
            f"{r.path} has no SPALP fit yet (still in the bootstrap: {teacher.history_.n} "
            f"episodes at step {ckpts[-1][0]}, the first fit comes after episode "
            f"{teacher.first_fit_at})"
        )
    keys = ("episode", "alpha", "regularized", "mean_reward")
    arrays = {k: np.array([f[k] for f in fits], dtype=np.float64) for k in keys}
    return _draw_alpha(arrays, float(teacher.history_.n), float(teacher.reward_bound),
                       f"{r.title} (step {ckpts[-1][0]})", out_png)


def _plot_training(
    runs: list[Path], out: Path, single: bool, skip: Callable[[str], None]
) -> list[Path]:
    """The training-run figures of :func:`plot_dir`."""
    loaded = [load_training_run(p) for p in runs]
    written: list[Path] = []
    for r in loaded:
        if not r.steps.size:
            skip(f"{r.path}: no evaluation rows yet (no {TRAIN_EVAL_FILE} or it is empty)")
    try:
        written.append(plot_eval_curve(loaded, out / "eval_curve.png"))
    except ValueError as exc:
        skip(f"eval_curve.png skipped: {exc}")
    mastery = [r for r in loaded if r.metric == "mastery" and r.steps.size]
    if mastery:
        try:
            written.append(plot_test_tasks(mastery, out / "test_tasks.png"))
        except ValueError as exc:
            skip(f"test_tasks.png skipped: {exc}")
    # Teacher figures for the first seed of each (env, teacher label), as for toy sweeps: they
    # show one curriculum each, and loading every checkpoint of every seed would be slow.
    firsts: dict[tuple[str, str], TrainingRun] = {}
    for r in sorted(loaded, key=lambda r: (r.seed, str(r.path))):
        firsts.setdefault((r.env, r.teacher_label), r)
    for r in sorted(firsts.values(), key=lambda r: str(r.path)):
        stem = "" if single else "_" + _slug(f"{r.env}_{r.teacher_label}_seed{r.seed}")
        if r.info.get("teacher") == "random":
            continue  # the random teacher fits no mixture
        for name, fn in (("mixtures", plot_training_mixtures), ("alpha", plot_training_alpha)):
            if name == "alpha" and r.info.get("teacher") != "spalp":
                continue
            try:
                written.append(fn(r, out / f"{name}{stem}.png"))
            except ValueError as exc:
                skip(f"{name}{stem}.png skipped: {exc}")
    return written


# ---------------------------------------------------------------------------- directories
def _slug(text: str) -> str:
    s = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9._=-]", "_", text)).strip("_")
    return s or "x"


def _has_spalp_fits(run: Run) -> bool:
    path = run.path / "fits.csv"
    if not path.is_file():
        return False
    with path.open(encoding="utf-8") as f:
        header = f.readline()
    return "alpha" in [h.strip() for h in header.split(",")]


def plot_dir(
    path: PathLike,
    out_dir: PathLike | None = None,
    *,
    on_skip: Callable[[str], None] | None = None,
) -> list[Path]:
    """Write every applicable figure of a run or sweep directory; return the PNG paths.

    * a ``spalp train`` run (``run.json`` and ``evaluation.csv``), or a folder with training runs
      below it (e.g. ``runs/walker/`` with one run per teacher): ``eval_curve.png`` (all runs,
      mean +- SE over seeds per teacher label), ``test_tasks.png`` (mastery runs, one panel
      each), and for the first seed of each non-random teacher label ``mixtures.png``
      (:func:`plot_training_mixtures`) and for SPALP ``alpha.png`` (:func:`plot_training_alpha`);
      below a folder these two get a ``_<env>_<teacher>_seed<k>`` suffix. Runs still in the
      bootstrap are skipped with a message. A sweep of RL runs gets these besides its own;
    * a sweep: ``curves.png`` over all runs; for the first seed of each teacher label of the first
      environment label (sorted): ``alpha_*.png`` (SPALP runs) and ``mixtures_*.png`` (runs with
      ``mixtures.npz`` and d >= 2);
    * a run: its ``curves.png``, and its alpha and mixture figures where applicable;
    * both: ``squash.png`` and ``squash_alp.png``.

    ``out_dir`` defaults to ``<path>/figures``. A figure that cannot be drawn (e.g. d = 1) is
    skipped with a message to ``on_skip`` (default: a ``UserWarning``). Raises ``ValueError``
    if ``path`` is neither a run nor a sweep directory.
    """
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{p} does not exist")
    out = Path(out_dir) if out_dir is not None else p / "figures"

    def skip(msg: str) -> None:
        if on_skip is None:
            warnings.warn(msg, UserWarning, stacklevel=3)
        else:
            on_skip(msg)

    if is_training_run_dir(p):
        return _plot_training([p], out, True, skip)
    training = [] if is_run_dir(p) else find_training_runs(p)
    if training and not is_sweep_dir(p):
        return _plot_training(training, out, False, skip)
    if is_run_dir(p):
        runs = [load_run(p)]
        detail = runs
    elif is_sweep_dir(p):
        runs = [load_run(r) for r in find_runs(p)]
        if not runs:
            raise ValueError(f"sweep directory {p} has no finished runs (no summary.json below)")
        first_env = sorted({r.env_label for r in runs})[0]
        firsts: dict[str, Run] = {}
        for r in sorted(runs, key=lambda r: (r.seed, str(r.path))):
            if r.env_label == first_env:
                firsts.setdefault(r.teacher_label, r)
        detail = [firsts[t] for t in sorted(firsts)]
    else:
        raise ValueError(
            f"{p} is neither a run directory (summary.json, or config.json with curve.csv), "
            "a training run (run.json and evaluation.csv), a folder of training runs, nor "
            "a sweep directory (sweep.json, or run directories below it)"
        )
    written: list[Path] = _plot_training(training, out, False, skip) if training else []
    if any(r.x.size for r in runs):
        written.append(plot_curves(runs, out / "curves.png"))
    else:
        skip(f"{p}: no curve rows yet, curves.png not written")
    for r in detail:
        stem = _slug(f"{r.env_label}_{r.teacher_label}_seed{r.seed}")
        if _has_spalp_fits(r):
            try:
                written.append(plot_alpha(r.path, out / f"alpha_{stem}.png"))
            except ValueError as exc:
                skip(f"alpha figure skipped: {exc}")
        if (r.path / "mixtures.npz").is_file():
            try:
                written.append(plot_mixtures(r.path, out / f"mixtures_{stem}.png"))
            except ValueError as exc:
                skip(f"mixture figure skipped: {exc}")
    written.append(plot_squash(out / "squash.png"))
    written.append(plot_squash_alp(out / "squash_alp.png"))
    return written


# ---------------------------------------------------------------------------- command line
def _cmd_plot(args: argparse.Namespace) -> int:
    try:
        paths = plot_dir(args.path, args.out,
                         on_skip=lambda m: print(f"spalp plot: {m}", file=sys.stderr))
    except ValueError as exc:
        print(f"spalp plot: error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:
        print(f"spalp plot: error: {exc}", file=sys.stderr)
        return 1
    for path in paths:
        print(path)
    return 0


def add_plot_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``plot RUN_OR_SWEEP_DIR [--out DIR]`` to an argparse subparsers object.

    The parser's default ``func`` takes the parsed args and returns an exit code (0: written,
    2: the path is neither a run nor a sweep directory, 1: matplotlib missing).
    """
    p = subparsers.add_parser(
        "plot",
        help="write PNG figures of a run, training run or sweep directory",
        description="Write PNG figures (curves, alpha, mixtures, squashing) of a toy run or sweep "
        "directory, or (eval_curve, test_tasks, mixtures, alpha) of a `spalp train` run or a "
        "folder of them; prints the paths written.",
    )
    p.add_argument("path", metavar="RUN_OR_SWEEP_DIR", help="a run or sweep directory")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="where to write the figures (default: RUN_OR_SWEEP_DIR/figures)")
    p.set_defaults(func=_cmd_plot)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m spalp.experiments.plots RUN_OR_SWEEP_DIR [--out DIR]``."""
    parser = argparse.ArgumentParser(prog="spalp")
    sub = parser.add_subparsers(dest="command", required=True)
    add_plot_parser(sub)
    args = parser.parse_args(["plot", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
