"""Does a default ``spalp train`` run use one torch thread? Wall time with and without OMP limits.

Usage::

    .venv/bin/python benchmarks/train_threads.py [--steps 3000] [--reps 3]

Runs the same short ``spalp train stump-tracks`` (the walker's reference SAC: [400, 300]
networks, batch 1000, learning_starts lowered to 500 so that gradient steps happen) as
subprocesses in four settings, ``--reps`` times each, alternating, and prints the median wall
time of each:

- ``default``: no thread variable set (spalp sets one torch thread itself);
- ``OMP_NUM_THREADS=1``: the variable users were told to set;
- ``--torch-threads 2``: two torch threads (one per core here);
- ``--torch-threads 2`` under ``OMP_NUM_THREADS=1`` is not run: torch's intra-op threads decide.

If spalp's default works, ``default`` and ``OMP_NUM_THREADS=1`` take the same time, and more
threads are no faster (or slower: the networks are small and the cores are shared).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CONFIG = {
    "sac": {"learning_starts": 500, "buffer_size": 50_000},
    "evaluation": {"n_tasks": 2, "max_episode_steps": 100},
    "logging": {"tensorboard": False},
}
SETTINGS = {
    "default": ({}, []),
    "OMP_NUM_THREADS=1": ({"OMP_NUM_THREADS": "1"}, []),
    "--torch-threads 2": ({}, ["--torch-threads", "2"]),
}


def one_run(tmp: Path, name: str, rep: int, steps: int) -> float:
    """Wall seconds of one ``spalp train`` subprocess in setting ``name``."""
    extra_env, flags = SETTINGS[name]
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    env.update(extra_env)
    cfg = tmp / "config.json"
    cfg.write_text(json.dumps(CONFIG))
    out = tmp / f"{name.replace(' ', '_').replace('=', '')}-{rep}"
    cmd = [sys.executable, "-m", "spalp.cli", "train", "stump-tracks", "--teacher", "alp-gmm",
           "--steps", str(steps), "--eval-every", str(steps), "--config", str(cfg),
           "--out", str(out), "--no-progress", *flags]  # fmt: skip
    start = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="env steps per run")
    parser.add_argument("--reps", type=int, default=3, help="runs per setting (alternating)")
    args = parser.parse_args()
    times: dict[str, list[float]] = {name: [] for name in SETTINGS}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.reps):
            for name in SETTINGS:
                times[name].append(one_run(Path(tmp), name, rep, args.steps))
                print(f"  rep {rep} {name}: {times[name][-1]:.1f} s", flush=True)
    print(f"\nspalp train stump-tracks, {args.steps} steps, median of {args.reps} (wall s):")
    base = statistics.median(times["OMP_NUM_THREADS=1"])
    for name, values in times.items():
        median = statistics.median(values)
        print(f"  {name:20s} {median:7.1f}   ({median / base:.2f} x OMP_NUM_THREADS=1)")


if __name__ == "__main__":
    main()
