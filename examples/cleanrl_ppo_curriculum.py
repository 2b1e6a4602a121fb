"""CleanRL-style PPO over ``gymnasium.vector`` with a curriculum: CartPole of varying gravity.

One file, no Stable-Baselines3: PPO in plain torch (CleanRL's ``ppo.py`` settings: 4 envs, 128
steps each per rollout, 4 epochs of 4 minibatches, GAE 0.95, clip 0.2, entropy 0.01, learning
rate 2.5e-4 annealed to 0), on a ``SyncVectorEnv`` of CartPole-v1 whose ``gravity`` and
``force_mag`` are set at every reset by ``TaskParams``. ``CurriculumVectorEnv`` (built by
``make_curriculum_vector_env``) hands each new episode a task from the ALP-GMM teacher and reports
each finished episode's return to it; the loop itself never sees the teacher.

Measured once (full budget, 149 504 env steps, seed 0, 1 CPU core, 145 s): the mean return of
the last 20 training episodes (sampled actions, on the teacher's tasks) rose from about 21 to
about 380, and the greedy policy scored a mean return of 471.2 (of at most 500) on the 9 test
tasks of the grid below. ``--smoke`` runs 2 048 steps (seconds) and only checks that it runs.

    python examples/cleanrl_ppo_curriculum.py            # the full run
    python examples/cleanrl_ppo_curriculum.py --smoke    # a few seconds
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from torch import nn
from torch.distributions import Categorical

from spalp import TaskSpace
from spalp.envs import TaskParams
from spalp.rl.gym_vector import make_curriculum_vector_env
from spalp.teachers import make

SPACE = TaskSpace([5.0, 5.0], [15.0, 15.0], names=("gravity", "force_mag"))


def make_env() -> gym.Env:
    """CartPole whose gravity and push force are the task (both read at every step)."""
    return TaskParams(gym.make("CartPole-v1"), SPACE)


def layer(n_in: int, n_out: int, std: float = 2**0.5) -> nn.Linear:
    lin = nn.Linear(n_in, n_out)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


class Agent(nn.Module):
    def __init__(self, n_obs: int, n_actions: int):
        super().__init__()
        self.critic = nn.Sequential(layer(n_obs, 64), nn.Tanh(), layer(64, 64), nn.Tanh(),
                                    layer(64, 1, 1.0))  # fmt: skip
        self.actor = nn.Sequential(layer(n_obs, 64), nn.Tanh(), layer(64, 64), nn.Tanh(),
                                   layer(64, n_actions, 0.01))  # fmt: skip

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x).squeeze(-1)

    def act(self, x: torch.Tensor, action: torch.Tensor | None = None):
        dist = Categorical(logits=self.actor(x))
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action), dist.entropy(), self.value(x)


def train(total_steps: int, seed: int, n_envs: int = 4, n_steps: int = 128) -> Agent:
    torch.manual_seed(seed)
    teacher = make("alp-gmm", SPACE, reward_range=(0.0, 500.0), fit_rate=50, seed=seed)
    envs = make_curriculum_vector_env(make_env, teacher, n_envs, seed=seed,
                                      autoreset_mode=AutoresetMode.SAME_STEP)  # fmt: skip
    agent = Agent(envs.single_observation_space.shape[0], envs.single_action_space.n)
    optimizer = torch.optim.Adam(agent.parameters(), lr=2.5e-4, eps=1e-5)
    obs_buf = torch.zeros((n_steps, n_envs, *envs.single_observation_space.shape))
    act_buf, logp_buf, rew_buf, done_buf, val_buf = (torch.zeros((n_steps, n_envs))
                                                     for _ in range(5))  # fmt: skip
    obs, _ = envs.reset()
    obs, done = torch.tensor(obs, dtype=torch.float32), torch.zeros(n_envs)
    running, finished = np.zeros(n_envs), []
    iterations = max(1, total_steps // (n_envs * n_steps))
    for it in range(iterations):
        for group in optimizer.param_groups:  # the learning rate, annealed to 0
            group["lr"] = 2.5e-4 * (1.0 - it / iterations)
        for t in range(n_steps):
            obs_buf[t], done_buf[t] = obs, done
            with torch.no_grad():
                action, logp, _, value = agent.act(obs)
            act_buf[t], logp_buf[t], val_buf[t] = action, logp, value
            # SAME_STEP: an ended sub-env is reset in this call (the teacher's next task) and
            # its first observation returned; the teacher got the ended episode's return.
            obs, reward, term, trunc, _ = envs.step(action.numpy())
            rew_buf[t] = torch.tensor(reward, dtype=torch.float32)
            ended = np.logical_or(term, trunc)
            running += reward
            finished += running[ended].tolist()
            running[ended] = 0.0
            obs = torch.tensor(obs, dtype=torch.float32)
            done = torch.tensor(ended, dtype=torch.float32)
        update(
            agent, optimizer, obs, done, (obs_buf, act_buf, logp_buf, rew_buf, done_buf, val_buf)
        )
        if (it + 1) % 10 == 0 or it + 1 == iterations:
            recent = np.mean(finished[-20:]) if finished else float("nan")
            print(f"step {(it + 1) * n_envs * n_steps:>7}: mean return of the last 20 episodes "
                  f"{recent:6.1f}; teacher: {teacher.n_episodes_} episodes")  # fmt: skip
    envs.close()
    return agent


def update(agent, optimizer, next_obs, next_done, buffers, gamma=0.99, lam=0.95) -> None:
    """GAE, then 4 epochs of 4 minibatches of the clipped PPO objective (CleanRL's ppo.py)."""
    obs, actions, logps, rewards, dones, values = buffers
    n_steps = rewards.shape[0]
    with torch.no_grad():
        advantages, last = torch.zeros_like(rewards), 0.0
        next_value = agent.value(next_obs)
        for t in reversed(range(n_steps)):
            not_done = 1.0 - (next_done if t == n_steps - 1 else dones[t + 1])
            after = next_value if t == n_steps - 1 else values[t + 1]
            delta = rewards[t] + gamma * after * not_done - values[t]
            advantages[t] = last = delta + gamma * lam * not_done * last
        returns = advantages + values
    b = [x.reshape(-1, *x.shape[2:]) for x in (obs, actions, logps, advantages, returns)]
    size = b[1].shape[0]
    for _ in range(4):
        order = torch.randperm(size)
        for mb in order.split(size // 4):
            o, a, old_logp, adv, ret = (x[mb] for x in b)
            _, logp, entropy, value = agent.act(o, a.long())
            ratio = (logp - old_logp).exp()
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            pg = torch.max(-adv * ratio, -adv * ratio.clamp(0.8, 1.2)).mean()
            loss = pg - 0.01 * entropy.mean() + 0.5 * ((value - ret) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
            optimizer.step()


def evaluate(agent: Agent, seed: int = 1000) -> float:
    """Greedy episodes on a 3 x 3 grid over the task space: their mean return."""
    grid = [[g, f] for g in (5.0, 10.0, 15.0) for f in (5.0, 10.0, 15.0)]
    returns = []
    for i, task in enumerate(grid):
        env = make_env()
        obs, _ = env.reset(seed=seed + i, options={"task": task})
        total, done = 0.0, False
        while not done:
            with torch.no_grad():
                logits = agent.actor(torch.tensor(obs, dtype=torch.float32))
            obs, reward, term, trunc, _ = env.step(int(logits.argmax()))
            total, done = total + float(reward), term or trunc
        env.close()
        returns.append(total)
    return float(np.mean(returns))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="2 048 steps: checks that it runs")
    parser.add_argument("--steps", type=int, default=150_000, help="env steps (default 150 000)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    start = time.perf_counter()
    agent = train(2048 if args.smoke else args.steps, args.seed)
    print(f"greedy mean return on 9 test tasks: {evaluate(agent):.1f} "
          f"({time.perf_counter() - start:.0f} s)")  # fmt: skip
