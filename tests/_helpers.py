"""Helpers shared by several test modules (imported as ``from _helpers import ...``)."""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def assert_png(path: Path) -> None:
    """``path`` is a non-trivial PNG file."""
    assert path.is_file(), path
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 5000, (path, len(data))


def write_csv(path: Path, header: list[str], rows: list[list[object]]) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def rl_cli(*argv: str) -> int:
    """Run ``spalp train`` / ``spalp evaluate`` through their own parsers; the exit code."""
    from spalp.rl.cli import add_evaluate_parser, add_train_parser

    parser = argparse.ArgumentParser(prog="spalp")
    sub = parser.add_subparsers(dest="command", required=True)
    add_train_parser(sub)
    add_evaluate_parser(sub)
    try:
        args = parser.parse_args(list(argv))
    except SystemExit as exc:  # a bad flag: argparse printed why, as under `spalp`
        return exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    return args.func(args)


#: A training config small enough for tests (tiny networks, short episodes, two test tasks).
TINY_TRAIN_CONFIG = """
[sac]
buffer_size = 5000
batch_size = 32
learning_starts = 200
net_arch = [16, 16]
device = "cpu"

[teacher]
fit_rate = 10

[env]
max_episode_steps = 60

[evaluation]
n_tasks = 2
max_episode_steps = 40
"""
