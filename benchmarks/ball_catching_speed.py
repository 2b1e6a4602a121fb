"""Control steps per second of ``spalp.envs.ball_catching.BallCatchingEnv`` on one core.

Runs the bare environment (no TimeLimit or checker wrappers) with zero actions and with uniformly
random actions, resetting whenever an episode ends (resets are included in the timing), and prints
the figures. Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/ball_catching_speed.py [--steps 20000]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from spalp.envs.ball_catching import BallCatchingEnv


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="control steps per setting")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.steps < 1:
        raise ValueError(f"--steps must be positive, got {args.steps}")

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


if __name__ == "__main__":
    main()
