"""Env steps per second of PPO on the point mass: the SB3 student, the JAX core, the runner.

Prints (no asserts), measured in one run on this machine, the median over ``--runs`` runs of
``--iterations`` PPO iterations at the reference settings (2048 env steps per iteration, 8
epochs x 32 minibatches, [64, 64] tanh, one env), random teacher, uniform contexts:

- **SB3**: ``stable_baselines3.PPO`` with the point-mass profile's ``[ppo]`` settings on
  ``spalp/PointMass-v0`` through the curriculum vec env (:mod:`spalp.rl.vec`), torch on one
  thread; ``learn`` only, no evaluation;
- **JAX**: :func:`spalp.rl.jax_ppo.train` (jitted rollout and update, the teacher on the host);
  compiled once before timing (the compile time is printed apart).

- **runner**: ``spalp reproduce point-mass`` (:func:`spalp.experiments.point_mass.run_point_mass`)
  with ``--runner-seeds`` random-teacher seeds in batches of ``--width`` over ``--jobs``
  processes, evaluations included, timed twice (``--iterations`` and 3 x ``--iterations``
  iterations, fresh folders); the warm rate is the extra env steps over the extra time, so that
  each process's compilation (paid once per process, about 10-30 s) cancels out. The estimate of
  the whole comparison (6 teachers x 20 seeds x 400 iterations) follows from that rate.

#21's targets for the runner: at least 15x the SB3 path per env step, and every teacher x 20
seeds x 400 iterations within 60 minutes on the 2 cores. Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/point_mass_students.py
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/point_mass_students.py --iterations 3 --runs 3
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

N_STEPS = 2048


def _teacher():
    from spalp.envs.point_mass import TASK_SPACE
    from spalp.teachers import make

    return make("random", TASK_SPACE, seed=0)


def sb3_steps_per_second(iterations: int, seed: int) -> float:
    """``learn`` of ``iterations`` x 2048 steps of SB3 PPO; env steps per second."""
    import torch
    from stable_baselines3 import PPO

    import spalp.envs  # noqa: F401  (registers spalp/PointMass-v0)
    from spalp.rl.config import resolve_config
    from spalp.rl.ppo import ppo_kwargs
    from spalp.rl.profiles import get_profile
    from spalp.rl.vec import make_curriculum_vec_env

    torch.set_num_threads(1)
    profile = get_profile("point-mass")
    cfg = resolve_config(profile.sac, {}, profile.ppo)
    venv = make_curriculum_vec_env("spalp/PointMass-v0", _teacher(), n_envs=1, seed=seed)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **ppo_kwargs(cfg))
    start = time.perf_counter()
    model.learn(total_timesteps=iterations * N_STEPS)
    wall = time.perf_counter() - start
    venv.close()
    return iterations * N_STEPS / wall


def jax_steps_per_second(iterations: int, seed: int) -> tuple[float, float]:
    """(env steps per second of ``iterations`` JAX PPO iterations, seconds of the first one)."""
    from spalp.rl.jax_ppo import train

    start = time.perf_counter()
    train(_teacher(), total_steps=N_STEPS, seed=seed)  # compiles the rollout and the update
    first = time.perf_counter() - start
    start = time.perf_counter()
    train(_teacher(), total_steps=iterations * N_STEPS, seed=seed)
    return iterations * N_STEPS / (time.perf_counter() - start), first


def runner_seconds(iterations: int, seeds: int, width: int, jobs: int) -> float:
    """Wall seconds of ``spalp reproduce point-mass`` (random teacher) in a fresh folder."""
    import tempfile
    from pathlib import Path

    from spalp.experiments.point_mass import run_point_mass

    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        run_point_mass(["random"], list(range(seeds)), iterations=iterations,
                       eval_every=iterations, width=width, jobs=jobs, out=Path(tmp),
                       progress=False)  # fmt: skip
        return time.perf_counter() - start


def runner_rate(iterations: int, seeds: int, width: int, jobs: int) -> tuple[float, float]:
    """(warm env steps per second of the runner, seconds of the short timing)."""
    short = runner_seconds(iterations, seeds, width, jobs)
    long = runner_seconds(3 * iterations, seeds, width, jobs)
    return 2 * iterations * seeds * N_STEPS / (long - short), short


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--runner-seeds", type=int, default=20)
    parser.add_argument("--width", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}; {args.iterations} iterations of "
          f"{N_STEPS} steps, median of {args.runs} runs")  # fmt: skip
    sb3 = [sb3_steps_per_second(args.iterations, seed) for seed in range(args.runs)]
    jx = [jax_steps_per_second(args.iterations, seed) for seed in range(args.runs)]
    sb3_rate = statistics.median(sb3)
    jax_rate = statistics.median(r for r, _ in jx)
    print(f"SB3 PPO: {sb3_rate:8.0f} env steps/s  (runs: {', '.join(f'{r:.0f}' for r in sb3)})")
    print(f"JAX PPO: {jax_rate:8.0f} env steps/s  (runs: {', '.join(f'{r:.0f}' for r, _ in jx)}; "
          f"the process's first iteration, compilation included: {jx[0][1]:.1f} s)")  # fmt: skip
    print(f"JAX / SB3 per env step, one seed: {jax_rate / sb3_rate:.1f}x")
    rate, short = runner_rate(args.iterations, args.runner_seeds, args.width, args.jobs)
    print(f"runner ({args.runner_seeds} seeds, width {args.width}, {args.jobs} jobs): {rate:8.0f} "
          f"env steps/s warm, {rate / sb3_rate:.1f}x SB3 (the {args.iterations}-iteration "
          f"timing took {short:.1f} s with compilation)")
    whole = 6 * 20 * 400 * N_STEPS / rate / 60
    print(f"every teacher x 20 seeds x 400 iterations at that rate: {whole:.0f} min "
          "(teacher costs other than random's not included)")


if __name__ == "__main__":
    main()
