"""Speed of the Stump Tracks walker against Gymnasium's classic BipedalWalker.

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/walker_speed.py [--steps 5000] [--reps 5]

Section 1 ("env"): environment steps per second with uniformly random actions, resets included
(each environment is built by ``gymnasium.make``, so both carry the same wrappers, including the
time limit). One repetition is ``--steps`` steps from a seeded reset; the script prints the median
and the range over ``--reps`` repetitions for

- ``BipedalWalker-v3`` (the baseline);
- ``spalp/StumpTracks-v0`` on the default task (0, 6), on the densest tall track (3, 0), and with
  a new uniformly random task at every reset (the curriculum-learning use);

and the ratio of each StumpTracks median to the baseline median.

Further sections (e.g. SAC training speed with a teacher) are meant to be added as functions
``section_<name>(args) -> None`` registered in ``SECTIONS``; ``--sections`` picks which run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")


def steps_per_second(make_env: Callable[[], Any], n_steps: int, seed: int, new_task=None) -> float:
    """Env steps per second over ``n_steps`` random-action steps, resets included.

    ``new_task(rng)``, when given, returns the task passed to each reset (StumpTracks only).
    """
    import numpy as np

    env = make_env()
    rng = np.random.default_rng(seed)
    env.action_space.seed(seed)

    def options():
        return None if new_task is None else {"task": new_task(rng)}

    try:
        start = time.perf_counter()
        env.reset(seed=seed, options=options())
        for _ in range(n_steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset(options=options())
        return n_steps / (time.perf_counter() - start)
    finally:
        env.close()


def section_env(args: argparse.Namespace) -> None:
    """Random-action steps/s of StumpTracks vs BipedalWalker-v3."""
    import gymnasium as gym

    import spalp.envs  # noqa: F401  (registers spalp/StumpTracks-v0)
    from spalp.envs.stump_tracks import StumpTracksEnv

    space = StumpTracksEnv.TASK_SPACE
    cases: dict[str, tuple[Callable[[], Any], Any]] = {
        "BipedalWalker-v3": (lambda: gym.make("BipedalWalker-v3"), None),
        "StumpTracks (0, 6) default": (lambda: gym.make("spalp/StumpTracks-v0"), None),
        "StumpTracks (3, 0) dense": (
            lambda: gym.make("spalp/StumpTracks-v0", task=(3.0, 0.0)),
            None,
        ),
        "StumpTracks uniform tasks": (
            lambda: gym.make("spalp/StumpTracks-v0"),
            lambda rng: space.sample_uniform(rng),
        ),
    }
    results: dict[str, list[float]] = {name: [] for name in cases}
    # Interleave the cases so slow drifts of the machine load hit all of them alike.
    for rep in range(args.reps):
        for name, (make_env, new_task) in cases.items():
            results[name].append(
                steps_per_second(make_env, args.steps, seed=rep, new_task=new_task)
            )

    base = statistics.median(results["BipedalWalker-v3"])
    print(f"== env: random-action steps/s ({args.steps} steps x {args.reps} reps, resets included)")
    print(f"{'case':<30} {'median':>9} {'min':>9} {'max':>9} {'vs classic':>11}")
    for name, values in results.items():
        med = statistics.median(values)
        print(
            f"{name:<30} {med:>9.0f} {min(values):>9.0f} {max(values):>9.0f} {med / base:>10.2f}x"
        )


SECTIONS: dict[str, Callable[[argparse.Namespace], None]] = {"env": section_env}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Stump Tracks walker speed benchmark")
    parser.add_argument("--steps", type=int, default=5000, help="env steps per repetition")
    parser.add_argument("--reps", type=int, default=5, help="repetitions per case")
    parser.add_argument(
        "--sections",
        nargs="+",
        default=list(SECTIONS),
        choices=list(SECTIONS),
        help="which sections to run",
    )
    args = parser.parse_args(argv)
    if args.steps < 1 or args.reps < 1:
        parser.error("--steps and --reps must be positive")
    for name in args.sections:
        SECTIONS[name](args)


if __name__ == "__main__":
    main()
