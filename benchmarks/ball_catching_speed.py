"""Control steps per second of ``spalp.envs.ball_catching.BallCatchingEnv`` on one core.

Runs the bare environment (no TimeLimit or checker wrappers) with zero actions and with uniformly
random actions, resetting whenever an episode ends (resets are included in the timing), and prints
the figures. With ``--catch-rates`` it also measures how often holding still (zero actions)
catches 200 throws from the easy initial distribution and from mu(c), for a few seeds. Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/ball_catching_speed.py [--steps 20000]
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/ball_catching_speed.py --catch-rates --seeds 5
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from spalp.envs.ball_catching import (
    BallCatchingEnv,
    sample_easy_context,
    sample_target_context,
)


def measure(env: BallCatchingEnv, actions: np.ndarray, seed: int) -> tuple[float, int]:
    """Run ``len(actions)`` control steps; return (steps per second, number of episodes)."""
    env.reset(seed=seed)
    episodes = 1
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
            episodes += 1
    elapsed = time.perf_counter() - t0
    return len(actions) / elapsed, episodes


def holding_still_catch_rate(env: BallCatchingEnv, tasks: np.ndarray, seed: int) -> float:
    """Fraction of the throws ``tasks`` (shape (n, 3)) that zero actions catch."""
    caught = 0
    zero = np.zeros(env.action_space.shape[0])
    for i, task in enumerate(tasks):
        env.reset(seed=seed + i, options={"task": task})
        while True:
            _, _, terminated, truncated, info = env.step(zero)
            if terminated or truncated:
                caught += bool(info["is_success"])
                break
    return caught / len(tasks)


def catch_rates(n_seeds: int, n_throws: int = 200) -> None:
    """Print holding-still catch rates (mean +- standard error over seeds)."""
    env = BallCatchingEnv()
    for name, sampler in (("easy", sample_easy_context), ("mu(c)", sample_target_context)):
        rates = [
            holding_still_catch_rate(env, sampler(np.random.default_rng(s), n_throws), 10_000 * s)
            for s in range(n_seeds)
        ]
        sem = np.std(rates, ddof=1) / np.sqrt(n_seeds) if n_seeds > 1 else float("nan")
        print(
            f"  holding still, {n_throws} throws from {name:5s}: catch rate "
            f"{np.mean(rates):.3f} +- {sem:.3f} (per seed: {', '.join(f'{r:.3f}' for r in rates)})"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="control steps per setting")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--catch-rates", action="store_true", help="also measure holding-still catch rates"
    )
    parser.add_argument("--seeds", type=int, default=5, help="seeds for --catch-rates")
    args = parser.parse_args()
    if args.steps < 1:
        raise ValueError(f"--steps must be positive, got {args.steps}")
    if args.seeds < 1:
        raise ValueError(f"--seeds must be positive, got {args.seeds}")

    env = BallCatchingEnv()
    rng = np.random.default_rng(args.seed)
    high = env.action_space.high.astype(np.float64)
    settings = {
        "zero actions": np.zeros((args.steps, env.action_space.shape[0])),
        "random actions": rng.uniform(-high, high, size=(args.steps, high.size)),
    }
    print(f"BallCatchingEnv, {args.steps} control steps per setting (5 substeps of 2 ms each)")
    for name, actions in settings.items():
        measure(env, actions[: min(500, args.steps)], args.seed)  # warm-up
        sps, episodes = measure(env, actions, args.seed)
        print(f"  {name:15s}: {sps:9.0f} control steps/s ({episodes} episodes)")
    env.close()
    if args.catch_rates:
        catch_rates(args.seeds)


if __name__ == "__main__":
    main()
