"""Control steps per second of ``spalp.envs.ball_catching.BallCatchingEnv`` on one core.

Runs the bare environment (no TimeLimit or checker wrappers) with zero actions and with uniformly
random actions, resetting whenever an episode ends (resets are included in the timing), and prints
the figures. With ``--catch-rates`` it also measures how often holding still (zero actions)
catches 200 throws from the easy initial distribution and from mu(c), for a few seeds. With
``--sac STEPS`` it also measures SAC training with the ``ball-catching`` profile's defaults
(through the curriculum glue, ``--n-envs`` workers in one process, torch on one thread): env
steps/s once gradient steps run (after the profile's 1000 warm-up steps, which are timed apart)
and the share of that time spent inside the environment (a wrapper around the made env
accumulates ``perf_counter`` time of its ``step`` and ``reset`` calls). Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/ball_catching_speed.py [--steps 20000]
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/ball_catching_speed.py --catch-rates --seeds 5
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/ball_catching_speed.py --steps 2000 --sac 3000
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


def sac_training_speed(
    steps: int, seed: int, teacher_name: str, device: str, n_envs: int = 1
) -> None:
    """Print SAC training steps/s (profile defaults) and the share of time spent in the env."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC

    import spalp.envs  # noqa: F401 - registers spalp/BallCatching-v0
    from spalp.rl.config import resolve_config
    from spalp.rl.profiles import get_profile
    from spalp.rl.train import _sac_kwargs, _teacher_options, init_hold_position
    from spalp.rl.vec import make_curriculum_vec_env
    from spalp.teachers import make

    torch.set_num_threads(1)
    profile = get_profile("ball-catching")
    cfg = resolve_config(profile.sac, {"sac": {"device": device}})
    clock = {"env": 0.0, "steps": 0}

    class Timed(gym.Wrapper):
        """Accumulates the wall time of the wrapped env's step and reset calls."""

        def step(self, action):  # type: ignore[no-untyped-def]
            t0 = time.perf_counter()
            out = self.env.step(action)
            clock["env"] += time.perf_counter() - t0
            clock["steps"] += 1
            return out

        def reset(self, **kwargs):  # type: ignore[no-untyped-def]
            t0 = time.perf_counter()
            out = self.env.reset(**kwargs)
            clock["env"] += time.perf_counter() - t0
            return out

    options = _teacher_options(profile, teacher_name, None, cfg)
    teacher = make(teacher_name, profile.task_space, seed=seed, **options)
    venv = make_curriculum_vec_env(
        lambda: Timed(gym.make(profile.env_id)), teacher, n_envs=n_envs, seed=seed
    )
    model = SAC(
        "MlpPolicy", venv, seed=seed, device=device, verbose=0, **_sac_kwargs(cfg, n_envs)
    )
    init_hold_position(model)
    warm = int(cfg["sac"]["learning_starts"])
    t0 = time.perf_counter()
    model.learn(total_timesteps=warm)  # warm-up: env steps only, no gradient steps
    t_warm, env_warm = time.perf_counter() - t0, clock["env"]
    clock["env"] = 0.0
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    elapsed = time.perf_counter() - t0
    venv.close()
    print(
        f"SAC, ball-catching profile ({teacher_name} teacher, {n_envs} env(s), device "
        f"{model.device}, batch {cfg['sac']['batch_size']}, net {cfg['sac']['net_arch']}, "
        f"1 gradient step per {n_envs} env step(s))"
    )
    print(
        f"  warm-up ({warm} steps, no gradient steps): {warm / t_warm:8.0f} steps/s, "
        f"env share {100 * env_warm / t_warm:4.1f}%"
    )
    print(
        f"  training ({steps} steps):                 {steps / elapsed:8.0f} steps/s, "
        f"env share {100 * clock['env'] / elapsed:4.1f}% "
        f"({teacher.n_episodes_} episodes in all)"
    )
    hours = 2_500_000 / (steps / elapsed) / 3600
    print(f"  the original 2.5 M steps at this rate: {hours:.1f} h")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="control steps per setting")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--catch-rates", action="store_true", help="also measure holding-still catch rates"
    )
    parser.add_argument("--seeds", type=int, default=5, help="seeds for --catch-rates")
    parser.add_argument(
        "--sac", type=int, default=0, metavar="STEPS",
        help="also time SAC training (profile defaults) for STEPS steps after the warm-up",
    )
    from spalp.teachers import available

    parser.add_argument(
        "--teacher", default="random",
        help=f"teacher of the --sac run ({', '.join(available())})",
    )
    parser.add_argument("--device", default="cpu", help="torch device of the --sac run")
    parser.add_argument("--n-envs", type=int, default=1, help="env workers of the --sac run")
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
    if args.sac < 0:
        raise ValueError(f"--sac must be non-negative, got {args.sac}")
    if args.sac:
        sac_training_speed(args.sac, args.seed, args.teacher, args.device, args.n_envs)


if __name__ == "__main__":
    main()
