"""Overhead of the teachers: time per episode outside fits, time per fit, peak memory.

Prints (no asserts), per teacher (random, alp-gmm, spalp):

- microseconds per ``sample()`` + ``update()`` on a 2-D task space: the median over the episodes
  whose update ran no mixture fit, and the amortised cost (the whole run minus the time spent in
  the mixture fits themselves, per episode), which also counts the nearest-neighbour lookups the
  history defers to the fit episodes; the amortised cost of a 100 000-episode ALP-GMM run, with
  the global memory and with ``memory="grid"``;
- the same per-episode figures for ALP-GMM and SPALP with ``memory="grid"`` (one FIFO per cell,
  neighbours looked up in the task's own cell; ``--grid-cells`` per dimension, unbounded and with
  a per-cell ``region_history``) next to the global memory, in one run;
- microseconds per episode of one deferred neighbour lookup of 250 episodes on large histories;
  and of 40 successive ones (amortised: tree rebuilds included), global and ``memory="grid"``;
- milliseconds per fit of the 9 candidate mixtures (k = 2..10) on 250 rows in d = 2 and 3 task
  dimensions (so 3 and 4 columns with the ALP), median over repeats, for both GMM backends (both
  run with BLAS/OpenMP threads limited to 1 by ``fit_best_mixture``);
- seconds for 100 000 ALP-GMM updates on one repeated task, on five repeated corner tasks mixed
  with sampled ones, and on sampled tasks (duplicate tasks must not make the exact neighbour
  search slower than distinct ones);
- peak traced memory (``tracemalloc``) over a run of 100 000 episodes, and the size of the state
  file saved at its end.

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/teacher_overhead.py
    .venv/bin/python benchmarks/teacher_overhead.py --episodes 5000 --memory-episodes 20000

Targets on the 2-core project machine: under 30 us per episode outside fits, under 20 ms per fit.
"""

from __future__ import annotations

import os

# Set before numpy is imported: threading only costs time on these tiny arrays.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse
import platform
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from spalp import TaskSpace
from spalp.teachers import Teacher, make
from spalp.teachers._gmm import fit_best_mixture

TEACHERS = ("random", "alp-gmm", "spalp")


def build(name: str, dim: int, seed: int, backend: str = "numpy", **extra: object) -> Teacher:
    """A teacher with the default (paper / original) hyperparameters on ``[0, 1]^dim``, plus the
    options ``extra``."""
    space = TaskSpace.unit(dim)
    if name == "random":
        return make(name, space, seed=seed)
    options: dict[str, object] = {"seed": seed, "gmm_backend": backend, **extra}
    if name == "spalp":
        options["reward_range"] = (0.0, 1.0)
    return make(name, space, **options)


def reward_of(task: np.ndarray, episode: int, noise: float) -> float:
    """A reward in [0, 1] that slowly grows near one corner: progress somewhere, not everywhere."""
    progress = min(1.0, episode / 20000.0)
    bump = float(np.exp(-10.0 * np.sum((task - 0.75) ** 2)))
    return min(1.0, max(0.0, progress * bump + noise))


def time_episodes(name: str, n: int, dim: int, seed: int, **options: object) -> dict[str, float]:
    """Timings of ``n`` sample/update episodes of one teacher.

    Returns ``median_us`` (median episode whose update ran no fit), ``amortised_us`` (all the
    time of the run except what ``fit_best_mixture`` itself took, per episode: this includes the
    deferred nearest-neighbour lookups, tree rebuilds, SPALP's alpha and the sampler set-up, which
    run inside the fit episodes), ``n_fits`` and ``fit_ms`` (median time in ``fit_best_mixture``).
    """
    import spalp.teachers.alp_gmm as alp_module

    teacher = build(name, dim, seed, **options)
    noise = np.random.default_rng(seed + 1).normal(0.0, 0.02, n)
    durations = np.empty(n)
    fit_mask = np.zeros(n, dtype=bool)
    fit_ns: list[int] = []
    n_fits = 0
    clock = time.perf_counter_ns
    original = alp_module.fit_best_mixture

    def timed_fit(*args: object, **kwargs: object) -> object:
        t0 = clock()
        out = original(*args, **kwargs)
        fit_ns.append(clock() - t0)
        return out

    alp_module.fit_best_mixture = timed_fit
    try:
        for i in range(n):
            t0 = clock()
            task = teacher.sample()
            t1 = clock()
            reward = reward_of(task, i, noise[i])  # the student's part: not timed
            t2 = clock()
            teacher.update(task, reward)
            durations[i] = clock() - t2 + t1 - t0
            fit_mask[i] = len(fit_ns) > n_fits
            n_fits = len(fit_ns)
    finally:
        alp_module.fit_best_mixture = original
    outside = durations[~fit_mask] / 1e3
    return {
        "median_us": float(np.median(outside)),
        "amortised_us": float((durations.sum() - sum(fit_ns)) / n / 1e3),
        "n_fits": len(fit_ns),
        "fit_ms": float(np.median(fit_ns)) / 1e6 if fit_ns else float("nan"),
    }


def time_lookups(sizes: tuple[int, ...], dim: int, seed: int, batch: int = 250) -> list[float]:
    """Microseconds per episode of one deferred lookup of ``batch`` new episodes on top of a
    history of ``n`` resolved ones (median of 7), the search structure already built."""
    from spalp.teachers._history import EpisodeHistory

    rng = np.random.default_rng(seed)
    out = []
    for n in sizes:
        history = EpisodeHistory(dim)
        for task in rng.random((n, dim)):
            history.add(task, 0.0)
        history.resolve()
        new = rng.random((batch, dim))
        times = []
        for _ in range(7):
            for task in new:
                history.add(task, 0.0)
            t0 = time.perf_counter_ns()
            history.resolve()
            times.append(time.perf_counter_ns() - t0)
            history.n = history._resolved = n  # drop the batch again
        out.append(float(np.median(times)) / batch / 1e3)
    return out


def time_lookups_amortised(
    sizes: tuple[int, ...],
    dim: int,
    seed: int,
    batch: int = 250,
    batches: int = 40,
    grid_cells: int | None = None,
) -> list[float]:
    """Microseconds per episode of the deferred lookups of ``batches`` successive batches of
    ``batch`` new episodes on top of a history of ``n`` resolved ones: their total time over
    their episodes, so the tree rebuilds they trigger are amortised as in a run. With
    ``grid_cells``, of the per-cell memory (``memory="grid"``)."""
    from spalp.teachers._history import EpisodeHistory
    from spalp.teachers._memory import RegionHistory

    rng = np.random.default_rng(seed)
    out = []
    for n in sizes:
        if grid_cells is None:
            history = EpisodeHistory(dim)
        else:
            history = RegionHistory(dim, low=np.zeros(dim), high=np.ones(dim), cells=grid_cells)
        history.extend(rng.random((n, dim)), np.zeros(n))
        history.resolve()
        total = 0
        for _ in range(batches):
            for task in rng.random((batch, dim)):
                history.add(task, 0.0)
            t0 = time.perf_counter_ns()
            history.resolve()
            total += time.perf_counter_ns() - t0
        out.append(total / (batches * batch) / 1e3)
    return out


REPEATED_CASES = ("one repeated task", "corners + sampled", "sampled")


def time_repeated(case: str, n: int, dim: int, seed: int) -> float:
    """Wall seconds of ``n`` ALP-GMM episodes (sample + update, fits included) whose updates
    report one repeated task, five repeated corner tasks on every other episode (sampled tasks in
    between), or the sampled tasks (see :data:`REPEATED_CASES`)."""
    teacher = build("alp-gmm", dim, seed)
    rng = np.random.default_rng(seed + 1)
    corners = np.vstack([np.zeros(dim), np.ones(dim), np.full(dim, 0.5), np.eye(dim)])[:5]
    rewards = rng.random(n)
    t0 = time.perf_counter()
    for i in range(n):
        task = teacher.sample()
        if case == REPEATED_CASES[0]:
            task = corners[2]
        elif case == REPEATED_CASES[1] and i % 2:
            task = corners[i // 2 % len(corners)]
        teacher.update(task, float(rewards[i]))
    return time.perf_counter() - t0


def fit_rows(dim: int, seed: int, n: int = 250) -> np.ndarray:
    """Rows ``[task..., ALP]`` like a fit window: uniform tasks, ALP high in one corner."""
    rng = np.random.default_rng(seed)
    tasks = rng.random((n, dim))
    alp = np.abs(0.3 * np.exp(-10.0 * np.sum((tasks - 0.75) ** 2, axis=1)) * rng.random(n))
    alp += np.abs(rng.normal(0.0, 0.01, n))
    return np.column_stack([tasks, alp])


def time_fits(dim: int, backend: str, repeats: int) -> tuple[float, list[int]]:
    """(median ms per fit of the 9 candidates, chosen k of each repeat)."""
    ms, ks = [], []
    fit_best_mixture(fit_rows(dim, 0), range(2, 11), seed=0, backend=backend)  # warm-up imports
    for r in range(repeats):
        X = fit_rows(dim, 100 + r)
        t0 = time.perf_counter()
        m = fit_best_mixture(X, range(2, 11), seed=r, backend=backend)
        ms.append((time.perf_counter() - t0) * 1e3)
        ks.append(m.k if m is not None else 0)
    return float(np.median(ms)), ks


def memory_run(name: str, n: int, dim: int, seed: int) -> tuple[float, float, float, float]:
    """(peak traced MiB, traced MiB at the end, state file MiB, wall seconds) after ``n`` episodes.

    The teacher is built inside the traced region, so its whole footprint counts.
    """
    noise = np.random.default_rng(seed + 1).normal(0.0, 0.02, n)
    tracemalloc.start()
    t0 = time.perf_counter()
    teacher = build(name, dim, seed)
    for i in range(n):
        task = teacher.sample()
        teacher.update(task, reward_of(task, i, noise[i]))
    wall = time.perf_counter() - t0
    current, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    with tempfile.TemporaryDirectory() as tmp:
        size = teacher.save(Path(tmp) / "state.npz").stat().st_size
    mib = 1024.0 * 1024.0
    return peak / mib, current / mib, size / mib, wall


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=10000, help="episodes of the timing runs")
    parser.add_argument(
        "--memory-episodes", type=int, default=100000, help="0 skips the memory runs"
    )
    parser.add_argument(
        "--long-episodes", type=int, default=100000, help="ALP-GMM amortised run; 0 skips it"
    )
    parser.add_argument(
        "--repeated-episodes", type=int, default=100000, help="repeated-task runs; 0 skips them"
    )
    parser.add_argument("--fit-repeats", type=int, default=15, help="fits timed per case")
    parser.add_argument("--dim", type=int, default=2, help="task dimensions of the episode runs")
    parser.add_argument("--grid-cells", type=int, default=4, help="cells per dimension, grid runs")
    parser.add_argument(
        "--grid-episodes", type=int, default=None, help="grid-memory runs (default --episodes)"
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    print(
        f"spalp teacher overhead -- python {platform.python_version()}, numpy {np.__version__}, "
        f"{os.cpu_count()} CPUs, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, "
        f"load average {os.getloadavg()[0]:.1f} (other processes inflate every figure)"
    )
    print(
        f"\nPer episode (sample + update), d = {args.dim}, {args.episodes} episodes, "
        "default hyperparameters (fit_rate 250, k = 2..10), numpy GMM backend"
    )
    print(
        f"{'teacher':<10}{'median us':>11}{'amortised us':>14}{'fits':>6}{'ms/fit in run':>15}"
    )
    for name in TEACHERS:
        t = time_episodes(name, args.episodes, args.dim, args.seed)
        fit_col = f"{t['fit_ms']:15.1f}" if t["n_fits"] else f"{'-':>15}"
        print(f"{name:<10}{t['median_us']:11.1f}{t['amortised_us']:14.1f}{t['n_fits']:6d}{fit_col}")
    print(
        "  median: episodes whose update ran no fit; amortised: the whole run minus the time in\n"
        "  fit_best_mixture, per episode (neighbour lookups are deferred to the fit episodes)"
    )
    if args.long_episodes > 0:
        for label, options in memory_cases(args.grid_cells)[:2]:
            t = time_episodes("alp-gmm", args.long_episodes, args.dim, args.seed, **options)
            print(
                f"alp-gmm ({label}) over {args.long_episodes} episodes: amortised "
                f"{t['amortised_us']:.1f} us, median {t['median_us']:.1f} us"
            )

    print_memory_cases(args)

    sizes = (1024, 8192, 32768, 131072)  # multiples of the block: the batch adds no tree
    print("\nDeferred neighbour lookup of 250 new episodes on a history of n, us per episode:")
    lookups = time_lookups(sizes, args.dim, 0)
    print("  " + "  ".join(f"n={n}: {us:.2f}" for n, us in zip(sizes, lookups, strict=True)))
    print(
        "Deferred lookups of 40 successive batches of 250 on a history of n, us per episode "
        "(amortised, tree rebuilds included), by memory:"
    )
    for label, cells in (("global", None), (f"grid {args.grid_cells}^d", args.grid_cells)):
        lookups = time_lookups_amortised(sizes, args.dim, 0, grid_cells=cells)
        values = "  ".join(f"n={n}: {us:.2f}" for n, us in zip(sizes, lookups, strict=True))
        print(f"  {label:<10}{values}")

    if args.repeated_episodes > 0:
        print(
            f"\nALP-GMM, {args.repeated_episodes} episodes (sample + update, fits included), "
            f"d = {args.dim}: wall seconds by the tasks reported"
        )
        for case in REPEATED_CASES:
            wall = time_repeated(case, args.repeated_episodes, args.dim, args.seed)
            print(f"  {case:<20}{wall:8.2f} s")

    print(f"\nPer fit of the 9 candidates (k = 2..10) on 250 rows, median of {args.fit_repeats}")
    print(f"{'d':<4}{'backend':<10}{'ms/fit':>9}   chosen k")
    for dim in (2, 3):
        for backend in ("numpy", "sklearn"):
            ms, ks = time_fits(dim, backend, args.fit_repeats)
            print(f"{dim:<4}{backend:<10}{ms:9.1f}   {ks}")

    if args.memory_episodes <= 0:
        return
    print(
        f"\nMemory over {args.memory_episodes} episodes (tracemalloc, d = {args.dim}; "
        "the run is slower under tracing)"
    )
    print(f"{'teacher':<10}{'peak MiB':>10}{'end MiB':>9}{'state MiB':>11}{'wall s':>8}")
    for name in TEACHERS:
        peak, end, size, wall = memory_run(name, args.memory_episodes, args.dim, args.seed)
        print(f"{name:<10}{peak:10.2f}{end:9.2f}{size:11.2f}{wall:8.1f}")


def memory_cases(cells: int) -> list[tuple[str, dict[str, object]]]:
    """(label, options) of the memory comparison: global, grid, grid with a per-cell FIFO."""
    grid: dict[str, object] = {"memory": "grid", "grid_cells": cells}
    return [
        ("global", {}),
        (f"grid {cells}^d", grid),
        (f"grid {cells}^d, region 64", {**grid, "region_history": 64}),
    ]


def print_memory_cases(args: argparse.Namespace) -> None:
    """Per-episode cost of ``memory="grid"`` next to the global memory, ALP-GMM and SPALP."""
    n = args.episodes if args.grid_episodes is None else args.grid_episodes
    print(
        f"\nPer episode by memory, d = {args.dim}, {n} episodes (median / amortised as above; "
        "grid lookups stay exact, in the task's own cell)"
    )
    print(f"{'teacher':<10}{'memory':<24}{'median us':>11}{'amortised us':>14}")
    for name in ("alp-gmm", "spalp"):
        for label, options in memory_cases(args.grid_cells):
            t = time_episodes(name, n, args.dim, args.seed, **options)
            print(f"{name:<10}{label:<24}{t['median_us']:11.1f}{t['amortised_us']:14.1f}")


if __name__ == "__main__":
    main()
