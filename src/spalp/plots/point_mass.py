"""The point-mass comparison's curves (``spalp reproduce point-mass``): per teacher, the mean over
seeds of the target set's discounted return and success rate and the uniform set's return, over
env steps, with a band of +- one standard error of the mean.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spalp.plots._mpl import PathLike, pyplot, save
from spalp.plots._style import legend_names, teacher_styles
from spalp.records import EVALUATION, find_runs, read_csv, read_run

__all__ = ["plot_point_mass"]

PANELS = (("mean_discounted_return_target", "target: mean discounted return"),
          ("success_rate_target", "target: success rate (%)"),
          ("mean_discounted_return_uniform", "uniform: mean discounted return"))  # fmt: skip


def _curves(root: Path) -> dict[str, list[dict[str, np.ndarray]]]:
    out: dict[str, list[dict[str, np.ndarray]]] = {}
    for path in find_runs(root):
        record = read_run(path)
        if record.kind == "point-mass" and record.summary is not None:
            cols = read_csv(path / EVALUATION, ("step", *(c for c, _ in PANELS)))
            out.setdefault(record.teacher, []).append(cols)
    return out


def plot_point_mass(out: PathLike, png: PathLike | None = None) -> Path:
    """``out/figures/curves.png`` (or ``png``) from the finished runs under ``out/runs``."""
    curves = _curves(Path(out) / "runs")
    if not curves:
        raise ValueError(f"no finished point-mass run under {Path(out) / 'runs'}")
    plt = pyplot()
    fig, axes = plt.subplots(1, len(PANELS), figsize=(5 * len(PANELS), 3.8))
    styles = teacher_styles(sorted(curves))
    names = legend_names(sorted(curves), styles)
    for teacher, runs in sorted(curves.items()):
        colour = styles[teacher].colour
        n = min(len(r["step"]) for r in runs)
        steps = runs[0]["step"][:n]
        for ax, (column, title) in zip(axes, PANELS, strict=True):
            values = np.stack([r[column][:n] for r in runs])
            mean = values.mean(axis=0)
            se = values.std(axis=0, ddof=1) / np.sqrt(len(runs)) if len(runs) > 1 else 0 * mean
            ax.plot(steps / 1000, mean, color=colour, label=f"{names[teacher]} ({len(runs)})")
            ax.fill_between(steps / 1000, mean - se, mean + se, color=colour, alpha=0.2)
            ax.set_title(title)
            ax.set_xlabel("env steps (thousands)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return save(fig, Path(out) / "figures" / "curves.png" if png is None else png)
