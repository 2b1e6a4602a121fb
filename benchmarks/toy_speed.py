"""Wall time of toy-hypercube runs: one 40 000-episode run per teacher in d = 2 and 3, and the grid.

    python benchmarks/toy_speed.py                 # single runs (median of --repeats)
    python benchmarks/toy_speed.py --grid --jobs 2 # also the whole Table 1 grid (264 runs)

Targets on the 2-core development machine: an ALP-GMM or SPALP run under 4 s; the grid under 15 min.
Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from spalp.experiments import toy  # noqa: F401
from spalp.experiments.runs import RunSpec, execute_run
from spalp.experiments.sweep import run_sweep
from spalp.experiments.table1 import table1_specs

TEACHERS = (("random", {}), ("alp-gmm", {}), ("spalp", {"reward_bound": -0.4}))


def single_runs(episodes: int, repeats: int) -> None:
    print(f"| d | teacher | seconds per {episodes}-episode run (median of {repeats}) |")
    print("|---|---|---:|")
    for d, n in ((2, 10), (3, 5)):
        for name, options in TEACHERS:
            times = []
            for r in range(repeats):
                spec = RunSpec(
                    kind="toy",
                    env={"dims": d, "cubes_per_dim": n},
                    teacher={"name": name, "options": options},
                    seed=r,
                    episodes=episodes,
                    labels={"env": f"d{d}", "teacher": name},
                )
                with tempfile.TemporaryDirectory() as tmp:
                    start = time.perf_counter()
                    execute_run(spec, Path(tmp) / "run")
                    times.append(time.perf_counter() - start)
            print(f"| {d} | {name} | {statistics.median(times):.2f} |", flush=True)


def grid(episodes: int, jobs: int) -> None:
    specs = table1_specs(episodes=episodes)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        result = run_sweep(specs, tmp, jobs=jobs, progress=True)
        wall = time.perf_counter() - start
    print(
        f"Table 1 grid: {len(result.summaries)} runs of {episodes} episodes, {jobs} jobs: "
        f"{wall:.0f} s ({wall / 60:.1f} min)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--grid", action="store_true", help="also time the whole Table 1 grid")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    single_runs(args.episodes, args.repeats)
    if args.grid:
        grid(args.episodes, args.jobs)


if __name__ == "__main__":
    main()
