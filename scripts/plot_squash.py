"""Draw SPALP's squashing-function figures (the same for every run, so not part of ``spalp plot``).

- ``squash.png``: ``f_a(x) = -a (1 - exp(x / a))`` for several alphas (the SPALP paper's Fig. 3);
- ``squash_alp.png``: two reward pairs with the same gap, whose squashed gaps (their ALPs) differ
  (the paper's Fig. 1).

Usage (from the repository root; needs the ``plot`` extra)::

    .venv/bin/python scripts/plot_squash.py                      # docs/results/toy/squash*.png
    .venv/bin/python scripts/plot_squash.py --out /tmp/figs --reward-bound -0.3

``--reward-bound`` picks the alpha of ``squash_alp.png`` as SPALP would for the pairs' four
rewards (:func:`spalp.teachers.solve_alpha`) instead of ``--alpha``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spalp.plots._mpl import PathLike, colours, pyplot, save
from spalp.teachers import solve_alpha, squash

#: Alphas of ``squash.png``.
ALPHAS = (0.1, 0.25, 0.5, 1.0, 2.0, 10.0)
#: (reward, neighbour's reward) pairs of ``squash_alp.png``: equal gaps at low and high rewards.
PAIRS = ((-0.9, -0.7), (-0.3, -0.1))
#: Where the figures of docs/results/README.md live.
DOCS_DIR = Path(__file__).resolve().parent.parent / "docs" / "results" / "toy"


def plot_squash(out_png: PathLike, alphas: Sequence[float] = ALPHAS) -> Path:
    """``f_a`` over the shifted normalised reward x in [-1.5, 0.2], one curve per alpha with its
    asymptote ``-a`` dashed, the identity (alpha -> inf) dotted, [-1, 0] shaded."""
    alphas = [float(a) for a in alphas]
    if not alphas or not all(a > 0 and math.isfinite(a) for a in alphas):
        raise ValueError(f"alphas must be a non-empty list of finite numbers > 0, got {alphas!r}")
    x = np.linspace(-1.5, 0.2, 400)
    fig, ax = pyplot().subplots(figsize=(7.0, 5.0))
    ax.axvspan(-1.0, 0.0, color="0.93", lw=0, label="rewards' range [-1, 0]")
    for a, c in zip(alphas, colours(len(alphas)), strict=True):
        ax.plot(x, squash(x, a), color=c, lw=1.8, label=f"alpha = {a:g}")
        ax.axhline(-a, color=c, ls="--", lw=0.9)
    ax.plot(x, x, color="k", ls=":", lw=1.4, label="identity (alpha = inf)")
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(-1.6, max(0.7, float(squash(x[-1:], min(alphas))[0])))
    ax.set_xlabel("shifted normalised reward x")
    ax.set_ylabel("f_alpha(x)")
    ax.set_title(
        "Squashing function f_alpha(x) = -alpha (1 - exp(x / alpha))\ndashed: the asymptotes -alpha"
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="lower right")
    fig.tight_layout()
    return save(fig, out_png)


def plot_squash_alp(
    out_png: PathLike,
    alpha: float = 0.5,
    pairs: Sequence[tuple[float, float]] = PAIRS,
    note: str = "",
) -> Path:
    """How squashing favours high rewards: equal reward gaps, unequal ALPs.

    Left: ``f_alpha`` on [-1, 0] with each pair's reward gap projected through the curve onto
    the y axis. Right: each pair's ALP ``|r1 - r0|`` without and with squashing. ``pairs``:
    (reward, neighbour's reward) in [-1, 0]; ``note``: added to the left panel's title.
    """
    a = float(alpha)
    if not (a > 0 and math.isfinite(a)):
        raise ValueError(f"alpha must be a finite number > 0, got {alpha!r}")
    pairs = [(float(r0), float(r1)) for r0, r1 in pairs]
    if not pairs or not all(-1 <= r <= 0 for p in pairs for r in p):
        raise ValueError(f"pairs must be (r0, r1) pairs of rewards in [-1, 0], got {pairs!r}")
    fig, (ax, ax_b) = pyplot().subplots(
        1, 2, figsize=(11.0, 4.6), gridspec_kw={"width_ratios": [3, 2]}
    )
    pair_colours = colours(len(pairs) + 2)[2:]
    gaps = _projections(ax, a, pairs, pair_colours)
    ax.set_title("Same reward gap, larger squashed gap at high rewards" + note)
    _alp_bars(ax_b, a, pairs, gaps, pair_colours)
    fig.tight_layout()
    return save(fig, out_png)


def _projections(
    ax: Any, a: float, pairs: list[tuple[float, float]], pair_colours: list[Any]
) -> list[float]:
    """The curve and each pair's gap projected through it; the squashed gaps."""
    x = np.linspace(-1.0, 0.0, 300)
    ax.plot(x, x, color="k", ls=":", lw=1.2, label="no squashing (identity)")
    ax.plot(x, squash(x, a), color="tab:blue", lw=2.0, label=f"f_alpha, alpha = {a:.3g}")
    floor = -1.0  # room for the identity, whose gaps stay equal
    gaps = []
    for (r0, r1), c in zip(pairs, pair_colours, strict=True):
        f0, f1 = float(squash(r0, a)), float(squash(r1, a))
        gaps.append(abs(f1 - f0))
        for r, f in ((r0, f0), (r1, f1)):
            ax.plot([r, r], [floor - 0.05, f], color=c, lw=0.9, ls="--")
            ax.plot([-1.0, r], [f, f], color=c, lw=0.9, ls="--")
        ax.axvspan(min(r0, r1), max(r0, r1), ymax=0.06, color=c, alpha=0.6)
        ax.axhspan(
            min(f0, f1),
            max(f0, f1),
            xmax=0.04,
            color=c,
            alpha=0.6,
            label=f"rewards {r0:g} -> {r1:g}: squashed gap {abs(f1 - f0):.3f}",
        )
    ax.set_xlim(-1.0, 0.0)
    ax.set_ylim(floor - 0.05, 0.02)
    ax.set_xlabel("shifted normalised reward r")
    ax.set_ylabel("squashed reward f_alpha(r)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="upper left")
    return gaps


def _alp_bars(
    ax: Any, a: float, pairs: list[tuple[float, float]], gaps: list[float], pair_colours: list[Any]
) -> None:
    """Each pair's ALP without (grey) and with squashing (the pair's colour)."""
    raw = [abs(r1 - r0) for r0, r1 in pairs]
    pos = np.arange(len(pairs))
    ax.bar(pos - 0.18, raw, width=0.36, color="0.6", label="ALP without squashing")
    ax.bar(
        pos + 0.18, gaps, width=0.36, color=pair_colours, label=f"ALP with f_alpha (alpha={a:.3g})"
    )
    ax.set_xticks(pos, [f"{r0:g} -> {r1:g}" for r0, r1 in pairs])
    ax.set_xlabel("reward pair (reward -> neighbour's reward)")
    ax.set_ylabel("ALP = |difference|")
    ax.set_title("ALP of each pair")
    ax.set_ylim(0, 1.3 * max(*raw, *gaps))
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize="small", loc="upper center")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=DOCS_DIR, help=f"folder (default {DOCS_DIR})")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--alpha", type=float, default=0.5, help="alpha of squash_alp.png")
    group.add_argument(
        "--reward-bound",
        type=float,
        default=None,
        help="solve squash_alp.png's alpha for the pairs' rewards and this r_b",
    )
    args = parser.parse_args(argv)
    alpha, note = args.alpha, ""
    if args.reward_bound is not None:
        rewards = [r for pair in PAIRS for r in pair]
        solved = solve_alpha(rewards, args.reward_bound)
        if solved is None:
            parser.error(f"the pairs' mean reward {np.mean(rewards):g} is not below r_b")
        alpha, note = solved, f"\n(alpha solved for r_b = {args.reward_bound:g})"
    print(plot_squash(args.out / "squash.png"))
    print(plot_squash_alp(args.out / "squash_alp.png", alpha, note=note))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
