"""Env steps per second of ``spalp/PointMass-v0`` (numpy only; target: over 20 000 steps/s).

Prints (no asserts) the median over ``--runs`` runs of ``--steps`` steps with uniform random
actions (drawn beforehand) and a reset whenever an episode ends, for the bare
:class:`~spalp.envs.point_mass.PointMassEnv` and for ``gymnasium.make("spalp/PointMass-v0")``
(with its TimeLimit, order-enforcing and passive-checker wrappers). Tasks are wide gates (few
crashes, so episodes last their 100 steps) and, separately, target-distribution gates (most
episodes crash at the wall within 20 steps: resets dominate).

Usage::

    .venv/bin/python benchmarks/point_mass_speed.py
    .venv/bin/python benchmarks/point_mass_speed.py --steps 50000 --runs 7
"""

from __future__ import annotations

import argparse
import platform
import time
from typing import Any

import gymnasium as gym
import numpy as np

import spalp.envs  # noqa: F401  (registers spalp/PointMass-v0)
from spalp.envs.point_mass import PointMassEnv

TASKS = {"wide gate (0, 6, 0.5)": [0.0, 6.0, 0.5], "target mu(c)": None}


def steps_per_second(env: Any, actions: np.ndarray, task: list[float] | None, seed: int) -> float:
    options = None if task is None else {"task": task}
    env.reset(seed=seed, options=options)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    print(f"python {platform.python_version()}, numpy {np.__version__}, gymnasium "
          f"{gym.__version__}; median of {args.runs} runs of {args.steps} steps\n")  # fmt: skip
    print("| env | tasks | steps/s (median) | min | max |")
    print("|---|---|---:|---:|---:|")
    rng = np.random.default_rng(0)
    for label, make_env in (("PointMassEnv", PointMassEnv),
                            ("gym.make", lambda: gym.make("spalp/PointMass-v0"))):  # fmt: skip
        for task_label, task in TASKS.items():
            rates = []
            for run in range(args.runs):
                actions = rng.uniform(-10.0, 10.0, (args.steps, 2)).astype(np.float32)
                rates.append(steps_per_second(make_env(), actions, task, seed=run))
            print(f"| {label} | {task_label} | {np.median(rates):,.0f} | {min(rates):,.0f} | "
                  f"{max(rates):,.0f} |")  # fmt: skip


if __name__ == "__main__":
    main()
