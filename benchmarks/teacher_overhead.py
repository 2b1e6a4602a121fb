"""Overhead of the teachers: time per episode outside fits, time per fit, peak memory.

Prints (no asserts), per teacher (random, alp-gmm, spalp):

- microseconds per ``sample()`` + ``update()`` (median over episodes, the episodes whose update
  ran a mixture fit excluded), on a 2-D task space;
- milliseconds per fit of the 9 candidate mixtures (k = 2..10) on 250 rows in d = 2 and 3 task
  dimensions (so 3 and 4 columns with the ALP), median over repeats, for both GMM backends (both
  run with BLAS/OpenMP threads limited to 1 by ``fit_best_mixture``);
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


def build(name: str, dim: int, seed: int, backend: str = "numpy") -> Teacher:
    """A teacher with the default (paper / original) hyperparameters on ``[0, 1]^dim``."""
    space = TaskSpace.unit(dim)
    if name == "random":
        return make(name, space, seed=seed)
    options: dict[str, object] = {"seed": seed, "gmm_backend": backend}
    if name == "spalp":
        options["reward_range"] = (0.0, 1.0)
    return make(name, space, **options)


def reward_of(task: np.ndarray, episode: int, noise: float) -> float:
    """A reward in [0, 1] that slowly grows near one corner: progress somewhere, not everywhere."""
    progress = min(1.0, episode / 20000.0)
    bump = float(np.exp(-10.0 * np.sum((task - 0.75) ** 2)))
    return min(1.0, max(0.0, progress * bump + noise))


def time_episodes(name: str, n: int, dim: int, seed: int) -> tuple[float, float, int, float]:
    """(median us per episode outside fits, mean us outside fits, number of fits, ms per fit)."""
    teacher = build(name, dim, seed)
    noise = np.random.default_rng(seed + 1).normal(0.0, 0.02, n)
    durations = np.empty(n)
    fit_mask = np.zeros(n, dtype=bool)
    n_fits = 0
    clock = time.perf_counter_ns
    for i in range(n):
        t0 = clock()
        task = teacher.sample()
        teacher.update(task, reward_of(task, i, noise[i]))
        durations[i] = clock() - t0
        fits = len(getattr(teacher, "fits_", ()))
        if fits != n_fits:
            fit_mask[i] = True
            n_fits = fits
    outside = durations[~fit_mask] / 1e3
    in_fit = durations[fit_mask] / 1e6
    fit_ms = float(np.median(in_fit)) if in_fit.size else float("nan")
    return float(np.median(outside)), float(np.mean(outside)), n_fits, fit_ms


def time_nearest(sizes: tuple[int, ...], dim: int, seed: int) -> list[tuple[int, float]]:
    """(n, best-of-7 us per nearest-neighbour query) for histories of ``n`` earlier episodes."""
    import timeit

    from spalp.teachers._history import EpisodeHistory

    rng = np.random.default_rng(seed)
    out = []
    for n in sizes:
        history = EpisodeHistory(dim)
        for task in rng.random((n, dim)):
            history.add(task, 0.0)
        query = rng.random(dim)
        history._nearest(query, 0)  # builds the k-d tree once
        reps = 200
        timer = timeit.Timer(lambda q=query, h=history: h._nearest(q, 0))
        best = min(timer.repeat(number=reps, repeat=7))
        out.append((n, best / reps * 1e6))
    return out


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
    parser.add_argument("--fit-repeats", type=int, default=15, help="fits timed per case")
    parser.add_argument("--dim", type=int, default=2, help="task dimensions of the episode runs")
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
    print(f"{'teacher':<10}{'median us':>11}{'mean us':>10}{'fits':>6}{'ms/fit in run':>15}")
    for name in TEACHERS:
        med, mean, n_fits, fit_ms = time_episodes(name, args.episodes, args.dim, args.seed)
        fit_col = f"{fit_ms:15.1f}" if n_fits else f"{'-':>15}"
        print(f"{name:<10}{med:11.1f}{mean:10.1f}{n_fits:6d}{fit_col}")

    print("\nNearest-neighbour query inside update (k-d tree over the first multiple of 2048 rows")
    print("plus brute force over the rest), best of 7, us:")
    sizes = (100, 1000, 2047, 2100, 4000, 100000)
    print("  " + "  ".join(f"n={n}: {us:.1f}" for n, us in time_nearest(sizes, args.dim, 0)))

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


if __name__ == "__main__":
    main()
