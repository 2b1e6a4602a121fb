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

Section 2 ("sac"): SAC training steps/s (the reference settings: batch 1000, [400, 300], one
gradient step per 10 env steps, 2 envs, one torch thread) with the ALP-GMM or SPALP teacher in the
loop against no teacher (each worker draws its own uniform task), and the teacher's cost in
percent. ``--sections env`` or ``--sections sac`` runs one of them.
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


def _sac_steps_per_second(with_teacher: str | None, steps: int, seed: int) -> float:
    """SAC (reference settings, 1 gradient step per 10 env steps) training steps/s on 2 envs."""
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import DummyVecEnv

    import spalp.envs  # noqa: F401
    from spalp.envs.stump_tracks import StumpTracksEnv
    from spalp.rl.vec import make_curriculum_vec_env
    from spalp.teachers import make

    torch.set_num_threads(1)
    space = StumpTracksEnv.TASK_SPACE
    n_envs = 2
    if with_teacher is None:
        # No teacher: each worker draws its own uniform task at every reset.
        class UniformTasks(gym.Wrapper):
            def __init__(self, env, rng):
                super().__init__(env)
                self._rng = rng

            def reset(self, *, seed=None, options=None):
                return self.env.reset(seed=seed, options={"task": space.sample_uniform(self._rng)})

        fns = [
            (lambda i=i: UniformTasks(gym.make("spalp/StumpTracks-v0"), np.random.default_rng(i)))
            for i in range(n_envs)
        ]
        venv = DummyVecEnv(fns)
    else:
        options = {"reward_range": (-150.0, 350.0)} if with_teacher != "random" else {}
        if with_teacher == "spalp":
            options["reward_bound"] = -0.1
        teacher = make(with_teacher, space, seed=seed, **options)
        inner = make_curriculum_vec_env("spalp/StumpTracks-v0", teacher, n_envs=n_envs, seed=seed)
        # Time the glue: outer timer around CurriculumVecEnv, inner timer around the SB3 vec env.
        inner.venv = _TimedVecEnv(inner.venv)
        venv = _TimedVecEnv(inner)
    model = SAC(
        "MlpPolicy",
        venv,
        learning_rate=1e-3,
        buffer_size=200_000,
        batch_size=1000,
        ent_coef=0.005,
        learning_starts=1000,
        train_freq=(10, "step"),
        gradient_steps=n_envs,
        policy_kwargs={"net_arch": [400, 300]},
        seed=seed,
        device="cpu",
    )
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    elapsed = time.perf_counter() - start
    if with_teacher is not None:
        glue = venv.seconds - inner.venv.seconds  # CurriculumVecEnv's own work, teacher included
        _SHARES.setdefault(with_teacher, []).append(100 * glue / elapsed)
    venv.close()
    return steps / elapsed


_SHARES: dict[str, list[float]] = {}


def _timed_vec_env_class():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class TimedVecEnv(VecEnvWrapper):
        """Accumulates the wall time spent in reset and step_wait of the wrapped vec env."""

        def __init__(self, venv):
            super().__init__(venv)
            self.seconds = 0.0

        def reset(self):
            t = time.perf_counter()
            out = self.venv.reset()
            self.seconds += time.perf_counter() - t
            return out

        def step_wait(self):
            t = time.perf_counter()
            out = self.venv.step_wait()
            self.seconds += time.perf_counter() - t
            return out

        def __getattr__(self, name):
            return getattr(self.venv, name)

    return TimedVecEnv


def _TimedVecEnv(venv):
    return _timed_vec_env_class()(venv)


def section_sac(args: argparse.Namespace) -> None:
    """SAC training steps/s with a curriculum teacher (SPALP, ALP-GMM) against none."""
    cases = {"no teacher (uniform tasks)": None, "alp-gmm": "alp-gmm", "spalp": "spalp"}
    steps = max(args.sac_steps, 2000)
    results: dict[str, list[float]] = {name: [] for name in cases}
    for rep in range(args.sac_reps):
        for name, teacher in cases.items():
            results[name].append(_sac_steps_per_second(teacher, steps, seed=rep))
    base = statistics.median(results["no teacher (uniform tasks)"])
    print(f"== sac: SAC training steps/s ({steps} steps x {args.sac_reps} reps, 2 envs, 1 thread)")
    print("   (end-to-end ratios mix in run-to-run noise: other tasks, other terrains, other SAC")
    print("    trajectories; the direct share below times the curriculum glue + teacher itself)")
    print(f"{'case':<30} {'median':>9} {'min':>9} {'max':>9} {'teacher cost':>13}")
    for name, values in results.items():
        med = statistics.median(values)
        print(
            f"{name:<30} {med:>9.1f} {min(values):>9.1f} {max(values):>9.1f} "
            f"{100 * (base / med - 1):>12.1f}%"
        )
    for name, shares in _SHARES.items():
        print(
            f"{name}: share of training wall time inside CurriculumVecEnv (teacher sample/update, "
            f"task queueing, pairing checks): median {statistics.median(shares):.2f}% "
            f"(max {max(shares):.2f}%)"
        )


SECTIONS: dict[str, Callable[[argparse.Namespace], None]] = {"env": section_env, "sac": section_sac}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Stump Tracks walker speed benchmark")
    parser.add_argument("--steps", type=int, default=5000, help="env steps per repetition")
    parser.add_argument("--reps", type=int, default=5, help="repetitions per case")
    parser.add_argument("--sac-steps", type=int, default=6000, help="SAC steps per repetition")
    parser.add_argument("--sac-reps", type=int, default=3, help="SAC repetitions per case")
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
