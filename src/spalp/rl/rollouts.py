"""Test episodes: an SB3 SAC policy as ``predict(obs) -> actions``, and one episode per test task.

As in the original ball catching, the catch rate is measured with the *stochastic* policy (actions
sampled from the squashed Gaussian, with a ``numpy.random.Generator`` seeded by the
``[evaluation] seed``: see :func:`sac_predictor`); the walker uses the mean action.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from spalp.rl.eval_progress import TaskProgress
from spalp.rl.metrics import EvaluationResult
from spalp.schema import check_int

if TYPE_CHECKING:
    from stable_baselines3 import SAC

__all__ = ["evaluate_tasks", "sac_predictor"]

Predict = Callable[[np.ndarray], np.ndarray]


def sac_predictor(
    model: SAC, *, deterministic: bool, rng: np.random.Generator | None = None
) -> Predict:
    """``predict(obs) -> actions`` of an SB3 SAC model, for :func:`evaluate_tasks`.

    Deterministic: ``model.predict(obs, deterministic=True)`` (the squashed mean action).
    Stochastic: samples ``tanh(mean + std * eps)`` with ``eps ~ N(0, 1)`` drawn from ``rng`` (not
    from torch's global generator, so evaluating neither depends on nor disturbs the training's
    randomness), then rescales to the action space as SB3 does. Actions: ``(k, *action_shape)``.
    """
    if deterministic:
        return lambda obs: model.predict(obs, deterministic=True)[0]
    if rng is None:
        raise ValueError("the stochastic SAC predictor needs a numpy.random.Generator rng")
    import torch

    policy = model.policy

    def predict(obs: np.ndarray) -> np.ndarray:
        obs_t, _ = policy.obs_to_tensor(obs)
        with torch.no_grad():
            mean, log_std, _ = policy.actor.get_action_dist_params(obs_t)
        mean, std = mean.cpu().numpy(), np.exp(log_std.cpu().numpy())
        squashed = np.tanh(mean + std * rng.standard_normal(mean.shape))
        action = policy.unscale_action(squashed.astype(np.float32))
        return np.clip(action, model.action_space.low, model.action_space.high)

    return predict


def evaluate_tasks(
    predict: Predict,
    make_env: Callable[[], Any],
    tasks: np.ndarray,
    *,
    threshold: float | None = None,
    seed: int = 0,
    batch: int = 50,
    progress: bool = False,
    desc: str = "evaluating",
    discount: float = 1.0,
) -> EvaluationResult:
    """Run one episode per task with actions ``predict(obs)``; returns, mastery and success flags.

    Parameters
    ----------
    predict:
        Maps a batch of observations ``(k, *obs_shape)`` to actions ``(k, *action_shape)``
        (``lambda obs: model.predict(obs, deterministic=True)[0]`` for an SB3 model).
    make_env:
        Gives a task-settable env; ``min(batch, len(tasks))`` of them are made and reused.
    tasks:
        Test tasks, float64 ``(n, d)`` in task units.
    threshold:
        A task is mastered when its return is strictly above it (``None``: no task is).
    seed:
        Episode ``i`` is reset with ``seed + i`` and ``options={"task": tasks[i]}``.
    batch:
        Episodes run side by side, stepped in lockstep with one ``predict`` call per step (a
        single policy forward pass for the whole batch instead of one per env step).
    progress, desc:
        Show finished episodes (``desc: 12/50 tasks``, see :class:`TaskProgress`).
    discount:
        Returns are ``sum_t discount**t * r_t`` (1: the plain sum of rewards).
    """
    tasks = np.asarray(tasks, dtype=np.float64)
    batch = check_int("batch", batch)
    returns = np.zeros(len(tasks))
    successes = np.zeros(len(tasks), dtype=bool)
    reported = False  # did the env ever put is_success in a terminal info?
    envs = [make_env() for _ in range(min(batch, len(tasks)))]
    bar = TaskProgress(len(tasks), desc, enabled=progress)
    try:
        for first in range(0, len(tasks), max(1, len(envs))):
            idx = list(range(first, min(first + len(envs), len(tasks))))
            episodes = _Episodes(envs, idx, returns, successes, bar, discount)
            reported |= episodes.run(predict, tasks, seed)
    finally:
        bar.close()
        for env in envs:
            env.close()
    mastered = returns > threshold if threshold is not None else np.zeros(len(tasks), bool)
    return EvaluationResult(
        returns=returns, mastered=mastered, successes=successes if reported else None
    )


class _Episodes:
    """One lockstep batch of test episodes: ``envs[j]`` runs task ``idx[j]``.

    Rewards are added to ``returns[idx[j]]`` and terminal ``info["is_success"]`` flags written to
    ``successes[idx[j]]`` (both arrays of all tasks, ``(n,)``), in place.
    """

    def __init__(
        self,
        envs: Sequence[Any],
        idx: list[int],
        returns: np.ndarray,
        successes: np.ndarray,
        bar: TaskProgress,
        discount: float = 1.0,
    ):
        self.envs, self.idx, self.returns, self.successes, self.bar = (
            envs, idx, returns, successes, bar,
        )  # fmt: skip
        self.discount = float(discount)
        self.weights = np.ones(len(idx))  # discount**t of each episode's next reward

    def run(self, predict: Predict, tasks: np.ndarray, seed: int) -> bool:
        """Reset, then step until every episode ended; whether any reported ``is_success``."""
        from spalp.rl.wrappers import check_task_echo

        obs = []
        for env, i in zip(self.envs, self.idx, strict=False):
            o, info = env.reset(seed=seed + i, options={"task": tasks[i]})
            check_task_echo(info, tasks[i], where="evaluation reset")
            obs.append(o)
        active = list(range(len(self.idx)))  # positions in idx still running
        reported = False
        while active:
            actions = predict(np.stack([obs[j] for j in active]))
            still = []
            for action, j in zip(actions, active, strict=True):
                o, reward, terminated, truncated, info = self.envs[j].step(action)
                self.returns[self.idx[j]] += self.weights[j] * float(reward)
                self.weights[j] *= self.discount
                obs[j] = o
                if not (terminated or truncated):
                    still.append(j)
                elif "is_success" in info:
                    reported = True
                    self.successes[self.idx[j]] = bool(info["is_success"])
            self.bar.update(len(active) - len(still))
            active = still
        return reported
