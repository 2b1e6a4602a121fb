"""``spalp plot RUN_OR_SWEEP_DIR [--out DIR]``: the figures of :func:`spalp.plots.plot_dir`."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from spalp._paths import os_error_line

__all__ = ["add_plot_parser", "main"]


def _cmd_plot(args: argparse.Namespace) -> int:
    from spalp.plots.dirs import plot_dir

    try:
        paths = plot_dir(
            args.path, args.out, on_skip=lambda m: print(f"spalp plot: {m}", file=sys.stderr)
        )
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

    The parser's ``func`` takes the parsed args and returns the exit code: 0 written (the paths
    printed, skipped figures said on stderr), 2 no run at the path, 1 matplotlib missing.
    """
    p = subparsers.add_parser(
        "plot",
        help="write PNG figures of a run, a sweep or a folder of training runs",
        description="Write PNG figures of the runs at or below a path: curves.png (toy % "
        "mastered), eval_curve.png (RL test-set evaluations), and per teacher label "
        "mixtures_*.png and (SPALP) alpha_*.png; of a teacher state file (.npz), its sampling "
        "density, mixtures and (SPALP) alpha; prints the paths written and says on stderr "
        "why any figure was skipped.",
    )
    p.add_argument(
        "path",
        metavar="RUN_OR_SWEEP_DIR",
        help="a run directory, a sweep directory, a folder with runs below it, or a teacher "
        "state file (teacher.save, a run's teacher.npz or checkpoint)",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="where to write the figures (default: RUN_OR_SWEEP_DIR/figures)",
    )
    p.set_defaults(func=_cmd_plot)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m spalp.plots RUN_OR_SWEEP_DIR [--out DIR]``; the exit code."""
    parser = argparse.ArgumentParser(prog="spalp")
    add_plot_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["plot", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args))
    except OSError as exc:  # one line, as under `spalp plot`
        print(f"spalp plot: error: {os_error_line(exc)}", file=sys.stderr)
    except (ValueError, TypeError) as exc:
        print(f"spalp plot: error: {exc}", file=sys.stderr)
    return 2
