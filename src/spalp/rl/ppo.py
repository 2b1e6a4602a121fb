"""The PPO student: its Stable-Baselines3 arguments, building or loading it, its sampled actions.

PPO collects ``n_steps`` env steps per worker, then runs ``n_epochs`` passes of minibatches of
``batch_size`` transitions (the point mass's reference: 2048 steps, 8 epochs of 32 minibatches).
The curriculum vec env is the same as SAC's (:mod:`spalp.rl.vec`). PPO has no replay buffer; its
checkpoints are taken at the end of a rollout, before the update (see
:class:`spalp.rl.callbacks.RolloutCheckpointCallback`): the model, the teacher, the tasks in
flight, the rollout and the random streams (``student_<step>.npz``) and the env workers
mid-episode (``envs_<step>.npz``). A resumed run makes the pending update, then collects on from
the saved observations: it goes on bit for bit like the uninterrupted run (on CPU).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["load_model", "new_model", "ppo_kwargs", "ppo_predictor"]


def ppo_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    """``PPO(...)`` keyword arguments from the resolved config's ``[ppo]`` section."""
    from spalp.rl.sac import activation_fn

    ppo = cfg["ppo"]
    grad = ppo["max_grad_norm"]
    return {
        "learning_rate": ppo["learning_rate"],
        "n_steps": ppo["n_steps"],
        "batch_size": ppo["batch_size"],
        "n_epochs": ppo["n_epochs"],
        "gamma": ppo["gamma"],
        "gae_lambda": ppo["gae_lambda"],
        "clip_range": ppo["clip_range"],
        "ent_coef": ppo["ent_coef"],
        "vf_coef": ppo["vf_coef"],
        # "none": no clipping (torch's clip_grad_norm_ with an infinite norm leaves gradients).
        "max_grad_norm": float("inf") if grad == "none" else grad,
        "policy_kwargs": {
            "net_arch": list(ppo["net_arch"]),
            "activation_fn": activation_fn(ppo["activation"]),
        },
    }


def new_model(
    venv: VecEnv, cfg: dict[str, Any], n_envs: int, seed: int, *, hold_position: bool
) -> PPO:
    """A fresh PPO on ``venv`` (SB3 seeds torch with ``seed``); ``hold_position`` is refused."""
    from stable_baselines3 import PPO

    if hold_position:
        raise ValueError("hold_position_init applies to SAC students only")
    return PPO("MlpPolicy", venv, seed=seed, device=cfg["ppo"]["device"], verbose=0,
               **ppo_kwargs(cfg))  # fmt: skip


def load_model(checkpoint: dict[str, Any], venv: VecEnv, cfg: dict[str, Any]) -> PPO:
    """The checkpoint's PPO on ``venv``.

    With the env workers saved (``checkpoint["envs"]``, ``venv`` rebuilt from them) the model
    keeps its last observations and goes on without a reset; otherwise they are dropped and
    ``learn`` resets the envs (restarting the tasks in flight).
    """
    from stable_baselines3 import PPO

    from spalp.rl.checkpoints import load_model_file

    if checkpoint.get("envs"):
        return load_model_file(PPO, checkpoint["model"], env=venv, device=cfg["ppo"]["device"],
                               force_reset=False)  # fmt: skip
    return load_model_file(PPO, checkpoint["model"], env=venv, device=cfg["ppo"]["device"],
                           custom_objects={"_last_obs": None})  # fmt: skip


def ppo_predictor(model: PPO, rng: np.random.Generator) -> Any:
    """``predict(obs) -> actions`` sampling PPO's Gaussian policy with noise from ``rng``
    (a discrete action space: its categorical policy, with ``rng``'s uniform draws).

    Actions are ``mean + std * eps`` (``eps ~ N(0, 1)`` from ``rng``, not torch's generator),
    clipped to the action box as SB3 clips them when stepping the env.
    """
    import torch

    policy = model.policy

    def predict(obs: np.ndarray) -> np.ndarray:
        obs_t, _ = policy.obs_to_tensor(obs)
        with torch.no_grad():
            dist = policy.get_distribution(obs_t).distribution
        if isinstance(dist, torch.distributions.Categorical):  # a discrete action space
            probs = dist.probs.cpu().numpy().astype(np.float64)
            cum = np.cumsum(probs / probs.sum(axis=1, keepdims=True), axis=1)
            draws = rng.random((len(probs), 1))
            return np.minimum((draws > cum).sum(axis=1), probs.shape[1] - 1)
        mean, std = dist.mean.cpu().numpy(), dist.stddev.cpu().numpy()
        action = mean + std * rng.standard_normal(mean.shape)
        return np.clip(action, model.action_space.low, model.action_space.high)

    return predict
