"""A spalp teacher as a Syllabus curriculum, serving SB3 PPO: CartPole of varying gravity.

``SpalpCurriculum(teacher)`` runs the ALP-GMM teacher behind Syllabus's multiprocessing
curriculum (``make_multiprocessing_curriculum``: the curriculum and its update thread in this
process, tasks and episode results through Syllabus's queues). Each env worker is
``GymnasiumSyncWrapper(SpalpTaskWrapper(TaskParams(CartPole)))``: Syllabus's task for the next
episode reaches the env at every reset, and every finished episode's return goes back to the
teacher. SB3's ``SubprocVecEnv`` (fork start method) runs the workers in their own processes and
resets each once per finished episode, the pace Syllabus's sync wrapper expects.

    python examples/syllabus_sb3.py            # 50 000 steps, a few minutes on one core
    python examples/syllabus_sb3.py --smoke    # 1 024 steps, seconds (needs the syllabus extra)
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import SubprocVecEnv
from syllabus.core import GymnasiumSyncWrapper, make_multiprocessing_curriculum

from spalp import TaskSpace
from spalp.envs import TaskParams
from spalp.integrations.syllabus import SpalpCurriculum, SpalpTaskWrapper
from spalp.teachers import make

SPACE = TaskSpace([5.0, 5.0], [15.0, 15.0], names=("gravity", "force_mag"))


class WorkerEnv:
    """What each worker process builds: a task-settable CartPole talking to the curriculum."""

    def __init__(self, curriculum):
        self.task_space, self.components = curriculum.task_space, curriculum.components

    def __call__(self) -> gym.Env:
        env = SpalpTaskWrapper(TaskParams(gym.make("CartPole-v1"), SPACE))
        return GymnasiumSyncWrapper(env, self.task_space, self.components)


def main(steps: int) -> None:
    teacher = make("alp-gmm", SPACE, reward_range=(0.0, 500.0), fit_rate=50, seed=0)
    curriculum = make_multiprocessing_curriculum(SpalpCurriculum(teacher))  # starts its thread
    try:
        venv = SubprocVecEnv([WorkerEnv(curriculum)] * 2, start_method="fork")
        model = PPO("MlpPolicy", venv, n_steps=256, batch_size=64, seed=0, device="cpu")
        model.learn(total_timesteps=steps)
        venv.close()
        time.sleep(0.5)  # the update thread passes the last returns on asynchronously
        with curriculum.unwrapped.lock:  # the thread calls the teacher: hold its lock
            print(f"teacher: {teacher.n_episodes_} episodes, metrics {teacher.metrics()}")
            teacher.save("syllabus_teacher.npz")
    finally:
        curriculum.stop()  # joins the thread, closes the queues


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="1 024 steps: checks that it runs")
    parser.add_argument("--steps", type=int, default=50_000)
    args = parser.parse_args()
    main(1024 if args.smoke else args.steps)
