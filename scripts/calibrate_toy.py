"""Calibrate the toy hypercube environment with the random teacher only.

The random teacher samples tasks uniformly from ``[0, 1]^d`` (``np.random.default_rng(seed)``),
so its score depends on the environment alone: the SPALP paper's random rows (Table 1) pin down
the environment's open choices without looking at any other teacher.

Usage (from the repository root)::

    OMP_NUM_THREADS=1 .venv/bin/python scripts/calibrate_toy.py            # the 8-row table
    OMP_NUM_THREADS=1 .venv/bin/python scripts/calibrate_toy.py --scan     # + parameter scans

Prints Markdown tables: final % of mastered cubes (mean +- standard error over seeds) beside the
paper's random rows, and the median environment time per ``episode()`` call.
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics
import time
from typing import Any

import numpy as np

from spalp.envs.hypercube import GROWTHS, TRANSFER_NEIGHBOURS, TRANSFER_UNSAMPLED, HypercubeEnv

# The SPALP paper's random-teacher rows (Table 1), % mastered +- standard error over 3 runs.
# Keys: (dims, growth, transfer).
PAPER_RANDOM = {
    (2, "linear", False): (14.67, 0.17),
    (2, "linear", True): (30.70, 0.37),
    (2, "sigmoid", False): (26.96, 0.29),
    (2, "sigmoid", True): (58.63, 0.57),
    (3, "linear", False): (15.47, 0.15),
    (3, "linear", True): (57.69, 1.51),
    (3, "sigmoid", False): (33.24, 0.79),
    (3, "sigmoid", True): (99.82, 0.08),
}
CUBES_PER_DIM = {2: 10, 3: 5}


def random_run(seed: int, episodes: int, **env_kwargs: Any) -> tuple[float, float]:
    """One random-teacher run. Returns (final % mastered, seconds spent inside ``episode``)."""
    env = HypercubeEnv(**env_kwargs)
    rng = np.random.default_rng(seed)
    tasks = rng.random((episodes, env.task_dims))
    scores = []
    t0 = time.perf_counter()
    for i, task in enumerate(tasks, start=1):
        env.episode(task)
        if i % 1000 == 0:  # the evaluation cadence used in the experiments
            scores.append(env.score())
    elapsed = time.perf_counter() - t0
    return env.score(), elapsed


def mean_se(values: list[float]) -> tuple[float, float]:
    """Mean and standard error of the mean (sample std / sqrt(n); 0 for a single value)."""
    mean = statistics.fmean(values)
    se = statistics.stdev(values) / math.sqrt(len(values)) if len(values) > 1 else 0.0
    return mean, se


def config_scores(
    dims: int, growth: str, transfer: bool, seeds: int, episodes: int, **kwargs: Any
) -> tuple[list[float], list[float]]:
    runs = [
        random_run(
            s, episodes, dims=dims, cubes_per_dim=CUBES_PER_DIM[dims], growth=growth,
            transfer=transfer, **kwargs,
        )
        for s in range(seeds)
    ]
    return [r[0] for r in runs], [r[1] for r in runs]


def main_table(seeds: int, episodes: int, env_kwargs: dict[str, Any]) -> None:
    print(f"Random teacher, {episodes} episodes, seeds 0..{seeds - 1}; env options {env_kwargs}\n")
    print("| d | cubes/dim | reward | transfer | spalp random (mean ± SE) | paper random | "
          "difference | env µs/episode (median) |")
    print("|---|---|---|---|---|---|---|---|")
    for (dims, growth, transfer), (p_mean, p_se) in PAPER_RANDOM.items():
        scores, secs = config_scores(dims, growth, transfer, seeds, episodes, **env_kwargs)
        mean, se = mean_se(scores)
        us = statistics.median(secs) / episodes * 1e6
        print(f"| {dims} | {CUBES_PER_DIM[dims]} | {growth} | {'yes' if transfer else 'no'} | "
              f"{mean:.2f} ± {se:.2f} | {p_mean:.2f} ± {p_se:.2f} | {mean - p_mean:+.2f} | "
              f"{us:.2f} |", flush=True)


def timing(episodes: int) -> None:
    """Median time of one ``episode()`` call, from 1000-call batches of a random-teacher run."""
    print("\n### Time per episode() call (median over 1000-call batches of one run)\n")
    print("| d | cubes/dim | reward | transfer | µs per call |")
    print("|---|---|---|---|---|")
    for dims, growth, transfer in itertools.product((2, 3), GROWTHS, (False, True)):
        env = HypercubeEnv(dims, CUBES_PER_DIM[dims], growth=growth, transfer=transfer)
        tasks = np.random.default_rng(0).random((episodes, dims))
        batches = []
        for start in range(0, episodes - 999, 1000):
            t0 = time.perf_counter()
            for task in tasks[start : start + 1000]:
                env.episode(task)
            batches.append((time.perf_counter() - t0) / 1000 * 1e6)
        print(f"| {dims} | {CUBES_PER_DIM[dims]} | {growth} | {'yes' if transfer else 'no'} | "
              f"{statistics.median(batches):.2f} |", flush=True)


def _rms(rows: dict[tuple[int, str, bool], float]) -> float:
    return math.sqrt(statistics.fmean((v - PAPER_RANDOM[k][0]) ** 2 for k, v in rows.items()))


def scan_unlock(seeds: int, episodes: int) -> None:
    print("\n### Unlocking rule (linear growth, no transfer)\n")
    print("| unlock | d=2 | d=3 |")
    print("|---|---|---|")
    for unlock in ("face", "face_previous", "diagonal"):
        cells = []
        for dims in (2, 3):
            m, se = mean_se(config_scores(dims, "linear", False, seeds, episodes,
                                          unlock=unlock)[0])
            cells.append(f"{m:.2f} ± {se:.2f}")
        print(f"| {unlock} | {' | '.join(cells)} |", flush=True)
    print("| paper | 14.67 ± 0.17 | 15.47 ± 0.15 |")


def scan_transfer(seeds: int, episodes: int) -> None:
    print("\n### Transfer rule (linear growth, transfer on)\n")
    print("| transfer_neighbours | transfer_unsampled | d=2 | d=3 | rms vs paper |")
    print("|---|---|---|---|---|")
    for neigh, unsampled in itertools.product(TRANSFER_NEIGHBOURS, TRANSFER_UNSAMPLED):
        if neigh == "unlock":  # the same set as "face" under the default unlocking rule
            continue
        rows, cells = {}, []
        for dims in (2, 3):
            m, se = mean_se(config_scores(dims, "linear", True, seeds, episodes,
                                          transfer_neighbours=neigh,
                                          transfer_unsampled=unsampled)[0])
            rows[(dims, "linear", True)] = m
            cells.append(f"{m:.2f} ± {se:.2f}")
        print(f"| {neigh} | {unsampled} | {' | '.join(cells)} | {_rms(rows):.2f} |", flush=True)
    print("| paper | | 30.70 ± 0.37 | 57.69 ± 1.51 | |")


def steps_for(count_at_threshold: float, midpoint: float, steepness: float,
              threshold: float = 75.0) -> float:
    """``sigmoid_steps`` at which the sigmoid reaches ``threshold`` after the given count."""
    unit = HypercubeEnv(growth="sigmoid", sigmoid_steps=1.0, sigmoid_midpoint=midpoint,
                        sigmoid_steepness=steepness)
    return count_at_threshold / unit.sigmoid_count(threshold)


def start_slope_ratio(midpoint: float, steepness: float) -> float:
    """Slope of the logistic at count 0 relative to its peak slope (1/4 at the midpoint)."""
    g0 = 1.0 / (1.0 + math.exp(steepness * midpoint))
    return g0 * (1.0 - g0) / 0.25


def scan_sigmoid(seeds: int, episodes: int, count_at_threshold: float) -> None:
    default = HypercubeEnv(growth="sigmoid")
    mid, steep = default.sigmoid_midpoint, default.sigmoid_steepness
    print(f"\n### Sigmoid scale (sigmoid growth, no transfer; default midpoint {mid}, "
          f"steepness {steep})\n")
    print("Only the number of samples needed to exceed 75 matters without transfer.\n")
    print("| count at 75 | sigmoid_steps | d=2 | d=3 | rms vs paper |")
    print("|---|---|---|---|---|")
    for c75 in (53.5, 54.5, 55.5, 56.5, 57.5, 58.5):
        steps = steps_for(c75, mid, steep)
        rows, cells = {}, []
        for dims in (2, 3):
            m, se = mean_se(config_scores(dims, "sigmoid", False, seeds, episodes,
                                          sigmoid_steps=steps, sigmoid_midpoint=mid,
                                          sigmoid_steepness=steep)[0])
            rows[(dims, "sigmoid", False)] = m
            cells.append(f"{m:.2f} ± {se:.2f}")
        print(f"| {c75} | {steps:.1f} | {' | '.join(cells)} | {_rms(rows):.2f} |", flush=True)
    print("| paper | | 26.96 ± 0.29 | 33.24 ± 0.79 | |")

    print(f"\n### Sigmoid shape (sigmoid growth, count at 75 fixed to {count_at_threshold})\n")
    print("start slope = slope at count 0 / peak slope (S-shaped: <= 0.5).\n")
    print("| midpoint | steepness | sigmoid_steps | start slope | d=2 no TL | d=3 no TL | "
          "d=2 TL | d=3 TL | rms vs paper (4 rows) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for midpoint, steepness in itertools.product((0.3, 0.4, 0.5), (2.0, 4.0, 6.0, 8.0)):
        steps = steps_for(count_at_threshold, midpoint, steepness)
        rows, cells = {}, []
        for transfer, dims in itertools.product((False, True), (2, 3)):
            m, _ = mean_se(config_scores(dims, "sigmoid", transfer, seeds, episodes,
                                         sigmoid_steps=steps, sigmoid_midpoint=midpoint,
                                         sigmoid_steepness=steepness)[0])
            rows[(dims, "sigmoid", transfer)] = m
            cells.append(f"{m:.2f}")
        print(f"| {midpoint} | {steepness} | {steps:.1f} | "
              f"{start_slope_ratio(midpoint, steepness):.2f} | {' | '.join(cells)} | "
              f"{_rms(rows):.2f} |", flush=True)
    print("| paper | | | | 26.96 | 33.24 | 58.63 | 99.82 | |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    parser.add_argument("--episodes", type=int, default=40_000, help="episodes per run")
    parser.add_argument("--scan", action="store_true", help="also scan the open choices")
    parser.add_argument("--scan-seeds", type=int, default=5, help="seeds per scan cell")
    parser.add_argument("--count-at-75", type=float, default=56.5,
                        help="sample count at which the scanned sigmoid shapes reach 75")
    args = parser.parse_args()
    if args.seeds < 1 or args.episodes < 1 or args.scan_seeds < 1:
        raise ValueError("--seeds, --episodes and --scan-seeds must be >= 1")
    main_table(args.seeds, args.episodes, {})
    timing(args.episodes)
    if args.scan:
        scan_unlock(args.scan_seeds, args.episodes)
        scan_transfer(args.scan_seeds, args.episodes)
        scan_sigmoid(args.scan_seeds, args.episodes, args.count_at_75)


if __name__ == "__main__":
    main()
