"""Your own Gymnasium env, made task-settable with ``TaskParams``, trained by SB3 PPO with a
curriculum, the teacher's metrics in SB3's logger and its fits in a fit log.

The env is a 1-D reaching task written here: a cart starts at 0 and must stop within 0.1 of a
goal at ``goal`` metres, pushed with a force in [-1, 1] against a ``friction`` coefficient. Both
are plain attributes, read at every reset and step, so ``TaskParams`` makes them the task (the
env itself knows nothing of tasks). SPALP chooses each episode's task; a ``CurriculumVecEnv``
(``make_curriculum_vec_env``) pairs every finished episode with the task its worker ran.
``TeacherLoggerCallback`` logs ``teacher/*`` and ``curriculum/*`` with SB3's own values
(``progress.csv`` and stdout below), ``FitLogCallback`` writes every mixture fit to
``fits.csv`` / ``mixtures.npz`` (what ``spalp plot`` draws), and the teacher is saved at the end.

    python examples/sb3_own_env.py            # 60 000 steps, a few minutes on one core
    python examples/sb3_own_env.py --smoke    # 1 024 steps, seconds
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.logger import configure

from spalp import TaskSpace
from spalp.envs import TaskParams
from spalp.rl.callbacks import FitLogCallback, TeacherLoggerCallback
from spalp.rl.vec import make_curriculum_vec_env
from spalp.teachers import make


class ReachEnv(gym.Env):
    """Push a cart from 0 to ``goal`` and stop there; ``friction`` slows it at every step."""

    metadata = {"render_modes": []}  # noqa: RUF012 - Gymnasium's convention

    def __init__(self, goal: float = 1.0, friction: float = 0.1, max_steps: int = 100):
        self.goal, self.friction, self.max_steps = goal, friction, max_steps
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def _obs(self) -> np.ndarray:
        return np.array([self.pos, self.vel, self.goal - self.pos], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.vel, self.t = float(self.np_random.uniform(-0.05, 0.05)), 0.0, 0
        return self._obs(), {}

    def step(self, action):
        force = float(np.clip(action[0], -1.0, 1.0))
        self.vel += 0.05 * (force - self.friction * self.vel * 10.0)
        self.pos += 0.1 * self.vel
        self.t += 1
        reached = abs(self.goal - self.pos) < 0.1 and abs(self.vel) < 0.1
        reward = 10.0 if reached else -0.1 * abs(self.goal - self.pos)
        return self._obs(), reward, reached, self.t >= self.max_steps, {"is_success": reached}


SPACE = TaskSpace([0.5, 0.0], [3.0, 0.5], names=("goal", "friction"))


def make_env() -> gym.Env:
    return TaskParams(ReachEnv(), SPACE)  # reset(options={"task": [goal, friction]})


def main(steps: int, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    # Returns lie in about [-30, 10]: the teacher's rewards 0 and 1.
    teacher = make("spalp", SPACE, reward_range=(-30.0, 10.0), reward_bound=-0.1, seed=0)
    venv = make_curriculum_vec_env(make_env, teacher, n_envs=2, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=64, seed=0, device="cpu")
    model.set_logger(configure(str(out / "sb3"), ["stdout", "csv"]))
    callbacks = CallbackList([
        TeacherLoggerCallback(teacher, venv),  # teacher/<metric>, curriculum/episodes, ...
        FitLogCallback(out, teacher),  # out/fits.csv and out/mixtures.npz
    ])  # fmt: skip
    model.learn(total_timesteps=steps, callback=callbacks)
    venv.close()
    teacher.save(out / "teacher.npz")  # examples/inspect_teacher.py reads it
    print(f"teacher: {teacher.n_episodes_} episodes, metrics {teacher.metrics()}")
    for i, task in enumerate([[0.5, 0.0], [1.5, 0.25], [3.0, 0.5]]):
        env = make_env()
        obs, _ = env.reset(seed=100 + i, options={"task": task})
        done = success = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            done, success = term or trunc, bool(info["is_success"])
        print(f"goal {task[0]:.1f} m, friction {task[1]:.2f}: {'reached' if success else 'missed'}")
    print(f"wrote {out}/sb3/progress.csv, {out}/fits.csv, {out}/teacher.npz")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="1 024 steps: checks that it runs")
    parser.add_argument("--steps", type=int, default=60_000)
    parser.add_argument("--out", default="runs/sb3-own-env", help="output folder")
    args = parser.parse_args()
    main(1024 if args.smoke else args.steps, Path(args.out))
