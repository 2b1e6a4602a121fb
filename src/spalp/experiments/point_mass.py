"""``spalp reproduce point-mass``: teachers x seeds of the JAX PPO student on the point mass.

Every (teacher, seed) run is a ``jax-ppo`` run (:mod:`spalp.rl.jax_runs`) in
``OUT/runs/<teacher>-s<seed>/``, the runs cut into vmapped batches of ``--width`` in teacher-major
order, the batches shared out over ``--jobs`` processes (batch ``i`` to process ``i mod jobs``;
a run's numbers depend on its width only, so the job count changes nothing). Running the same
command again resumes: complete runs are kept, the others continue from their checkpoints.

At the end the runs are written as data (``OUT/data/point_mass_jax.csv``: one row per run with
the final metrics and the mean over the evaluations; ``point_mass_jax_curves.csv``: every
evaluation) and the report (:mod:`spalp.experiments.point_mass_report`, the tests of
``docs/results/point_mass_plan.md``) to ``OUT/report.md``.
"""

from __future__ import annotations

import multiprocessing
import os
from pathlib import Path
from typing import Any

from spalp.schema import check_int

__all__ = ["DATA_NAME", "run_point_mass", "run_specs"]

DATA_NAME = "point_mass_jax"
ITERATION_STEPS = 2048


def run_specs(teachers: list[str], seeds: list[int], out: Path) -> list[Any]:
    """The runs, teacher-major: ``OUT/runs/<teacher>-s<seed>``."""
    from spalp.rl.jax_runs import JaxRun
    from spalp.teachers import get_class

    names = [get_class(t).name for t in teachers]
    if len(set(names)) != len(names):
        raise ValueError(f"--teachers names a teacher twice: {teachers}")
    return [JaxRun(t, s, out / "runs" / f"{t}-s{s}") for t in names for s in seeds]


def _job(runs: list[Any], options: dict[str, Any]) -> None:
    """One process's share of the batches (spawned: JAX does not survive a fork)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from spalp.rl.jax_runs import train_runs

    train_runs(runs, **options)


def _shares(runs: list[Any], width: int, jobs: int) -> list[list[Any]]:
    """Batch ``i`` of ``width`` runs goes to share ``i mod jobs`` (a partial last batch stays
    last in its share, so each share cuts into the same batches)."""
    batches = [runs[i : i + width] for i in range(0, len(runs), width)]
    shares: list[list[Any]] = [[] for _ in range(min(jobs, len(batches)))]
    for i, batch in enumerate(batches):
        shares[i % len(shares)].extend(batch)
    return shares


def run_point_mass(
    teachers: list[str],
    seeds: list[int],
    *,
    iterations: int,
    eval_every: int,
    width: int,
    jobs: int,
    out: Path,
    progress: bool = True,
    bootstrap_truncation: bool = False,
) -> Path:
    """Train every (teacher, seed) run, then write the data and the report; returns the report.

    ``iterations``: PPO iterations of 2048 env steps per run; ``eval_every``: iterations between
    evaluations (the last iteration is always evaluated); ``bootstrap_truncation``: treat the
    100-step time limit as SB3's PPO does (bootstrapped) instead of as a terminal state.
    """
    from spalp.experiments.point_mass_report import write_outputs
    from spalp.rl.jax_ppo import PPOConfig

    iterations = check_int("iterations", iterations, ge=1)
    eval_every = check_int("eval_every", eval_every, ge=1)
    jobs = check_int("jobs", jobs, ge=1)
    width = check_int("width", width, ge=1)
    if not seeds:
        raise ValueError("no seeds: --n-seeds must be at least 1")
    runs = run_specs(teachers, seeds, out)
    options = {
        "steps": iterations * ITERATION_STEPS, "eval_every": eval_every * ITERATION_STEPS,
        "width": width, "resume": True, "progress": progress,
        "config": PPOConfig(bootstrap_truncation=bool(bootstrap_truncation)),
    }  # fmt: skip
    shares = _shares(runs, width, jobs)
    if len(shares) == 1:
        _job(shares[0], options)
    else:
        from concurrent.futures import ProcessPoolExecutor

        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(len(shares), mp_context=context) as pool:
            for done in [pool.submit(_job, share, options) for share in shares]:
                done.result()  # re-raises a worker's error here
    return write_outputs(out)


def add_parser(rep_sub: Any, handler: Any) -> None:
    """``spalp reproduce point-mass`` (hooked into ``spalp reproduce`` by :mod:`spalp.cli`, whose
    ``handler`` runs it: :func:`run_point_mass`, then the figures)."""
    from spalp.schema import OUT, flag_type
    from spalp.teachers import available

    p = rep_sub.add_parser(
        "point-mass", help="every teacher x seeds of the JAX PPO student on the point mass",
        description="Train (teacher, seed) runs of the jax-ppo student on the point mass, "
        "vmapped in batches of --width, then write OUT/data/point_mass_jax.csv and "
        "OUT/report.md. Running it again resumes.",
    )  # fmt: skip
    p.add_argument(
        "--teachers",
        nargs="+",
        default=available(),
        help=f"teachers (default: every registered one: {' '.join(available())})",
    )
    p.add_argument("--n-seeds", type=_count("n_seeds"), default=20, help="seeds per teacher (20)")
    p.add_argument(
        "--first-seed",
        type=_count("first_seed", 0),
        default=1000,
        help="seeds first-seed ... first-seed + n-seeds - 1 (default 1000)",
    )
    p.add_argument(
        "--iterations",
        type=_count("iterations"),
        default=400,
        help="PPO iterations of 2048 env steps per run (default 400, the reference's)",
    )
    p.add_argument(
        "--eval-every",
        type=_count("eval_every"),
        default=10,
        help="iterations between evaluations (default 10)",
    )
    p.add_argument("--width", type=_count("width"), default=10, help="runs per vmapped batch")
    p.add_argument("--jobs", type=_count("jobs"), default=1, help="processes (default 1)")
    p.add_argument("--bootstrap-truncation", action="store_true",
                   help="bootstrap the value at the 100-step time limit, as SB3's PPO does "
                   "(default: a terminal state, as the reference's PPO2)")  # fmt: skip
    p.add_argument("--out", type=flag_type(OUT, "out"), required=True)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--no-plots", action="store_true", help="no figures in OUT/figures")
    p.set_defaults(func=handler)  # fmt: skip


def _count(name: str, low: int = 1) -> Any:
    def parse(text: str) -> int:
        import argparse

        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--{name.replace('_', '-')}: expected an integer, "
                                             f"got {text!r}") from None  # fmt: skip
        if value < low:
            raise argparse.ArgumentTypeError(f"--{name.replace('_', '-')} must be >= {low}, "
                                             f"got {value}")  # fmt: skip
        return value

    return parse
