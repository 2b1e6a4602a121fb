"""matplotlib, lazily: pyplot on the Agg backend, saving PNGs, colours, panel grids, file stems.

Nothing here imports matplotlib at module import: ``import spalp.plots`` (and the ``spalp`` CLI
parser) stays light. The ``plot`` extra (``pip install 'spalp-rl[plot]'``) provides matplotlib.
"""

from __future__ import annotations

import io
import math
import os
import re
from pathlib import Path
from typing import Any

from spalp._atomic import atomic_write_bytes

__all__ = ["DPI", "PathLike", "colours", "hide_unused", "panel_grid", "pyplot", "save", "slug"]

PathLike = str | os.PathLike[str]

#: Dots per inch of every PNG written.
DPI = 120


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend; ``ImportError`` naming the extra without it."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("plotting needs matplotlib: pip install 'spalp-rl[plot]'") from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def check_png(out_png: PathLike) -> Path:
    """``out_png`` as a path; ``ValueError`` unless it ends in ``.png``."""
    out = Path(out_png)
    if out.suffix.lower() != ".png":
        raise ValueError(f"figures are written as PNG: the file name must end in .png, got {out}")
    return out


def save(fig: Any, out_png: PathLike) -> Path:
    """Write ``fig`` to ``out_png`` (``.png``, parent folders made), close it; the path.

    The PNG is rendered in memory and written atomically (a reader never sees half a figure).
    """
    out = check_png(out_png)
    plt = pyplot()
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    finally:
        plt.close(fig)
    return atomic_write_bytes(out, buf.getvalue())


def colours(n: int) -> list[Any]:
    """``n`` distinct RGBA colours (tab10, or tab20 beyond ten)."""
    plt = pyplot()
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
    return [cmap(i % cmap.N) for i in range(n)]


def panel_grid(
    n: int,
    panel: tuple[float, float],
    *,
    max_cols: int = 3,
    extra_width: float = 0.0,
    constrained: bool = False,
) -> tuple[Any, list[Any]]:
    """A figure with ``n`` panels in rows of at most ``max_cols``: ``(fig, axes)``.

    ``panel``: (width, height) of one panel in inches; ``extra_width``: inches added (colour
    bars); ``constrained``: constrained layout. The unused panels of the last row are hidden.
    """
    plt = pyplot()
    ncols = max(1, min(n, max_cols))
    nrows = max(1, math.ceil(n / ncols))
    size = (panel[0] * ncols + extra_width, panel[1] * nrows)
    fig, axes = plt.subplots(
        nrows, ncols, figsize=size, squeeze=False, layout="constrained" if constrained else None
    )
    flat = list(axes.flat)
    hide_unused(flat, n)
    return fig, flat[:n]


def hide_unused(axes: list[Any], n: int) -> None:
    """Hide the panels ``axes[n:]``."""
    for ax in axes[n:]:
        ax.set_visible(False)


def slug(text: str) -> str:
    """A file-name stem from a label: ``spalp(rb=-0.4)`` -> ``spalp_rb=-0.4``."""
    s = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9._=-]", "_", text)).strip("_")
    return s or "x"
