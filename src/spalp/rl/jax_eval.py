"""Test-set evaluation of JAX PPO policies on the JAX point mass (the ``jax-ppo`` student).

The same protocol as the SB3 path's :class:`~spalp.rl.evaluator.Evaluator` for the point mass:
one episode per task of each of the profile's test sets (``target``, ``uniform``; 50 contexts
each), the **stochastic** policy, the discounted return (``gamma`` 0.95, the profile's
``return_discount``) and success (``info["is_success"]`` of the episode's last step). The
random draws (actions and dynamics noise) come from ``jax.random.PRNGKey(seed)``, fresh at every
evaluation, one key per test set: every evaluation of every run sees the same noise, as the SB3
path's ``default_rng([evaluation] seed)`` does (the streams themselves differ between the two
paths).

:func:`evaluate_batch` evaluates a batch of runs (a leading axis on the parameters) at once.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from spalp.envs import point_mass_jax as pmj
from spalp.rl import jax_ppo
from spalp.rl.metrics import EvaluationResult, SuccessEvaluation

__all__ = ["evaluate_batch", "evaluate_tasks", "results"]


@partial(jax.jit, static_argnames=("env_params", "gamma"))
def evaluate_tasks(
    params: dict[str, Any],
    tasks: jax.Array,
    key: jax.Array,
    env_params: pmj.EnvParams,
    gamma: float,
) -> tuple[jax.Array, jax.Array]:
    """One stochastic episode per row of ``tasks`` (``(n, task_dim)``, task units).

    Returns ``(discounted_returns, successes)``, float32 and bool ``(n,)``. An episode ends at a
    crash or after ``env_params.max_episode_steps`` steps; the env ignores steps after that.
    """
    n = tasks.shape[0]
    obs, state = jax.vmap(pmj.reset, in_axes=(None, 0, None))(key, tasks, env_params)

    def body(carry, step_key):
        obs, state, ret, discount, success = carry
        k_act, k_env = jax.random.split(step_key)
        mean, log_std = jax_ppo.policy(params, obs)
        action = mean + jnp.exp(log_std) * jax.random.normal(k_act, mean.shape)
        keys = jax.random.split(k_env, n)
        step = jax.vmap(pmj.step, in_axes=(0, 0, 0, None))
        obs, state, reward, terminated, truncated, info = step(keys, state, action, env_params)
        ended = terminated | truncated
        success = success | (ended & info["is_success"])
        return (obs, state, ret + discount * reward, discount * gamma, success), None

    zeros = jnp.zeros((n,), jnp.float32)
    carry = (obs, state, zeros, jnp.ones((n,), jnp.float32), jnp.zeros((n,), bool))
    keys = jax.random.split(key, env_params.max_episode_steps)
    (_, _, ret, _, success), _ = jax.lax.scan(body, carry, keys)
    return ret, success


@partial(jax.jit, static_argnames=("env_params", "gamma"))
def _evaluate_stack(params, tasks, key, env_params, gamma):
    return jax.vmap(evaluate_tasks, in_axes=(0, None, None, None, None))(
        params, tasks, key, env_params, gamma
    )


def evaluate_batch(
    params: dict[str, Any],
    sets: dict[str, np.ndarray],
    *,
    seed: int,
    env_params: pmj.EnvParams,
    gamma: float,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every run of a batch (``params`` with a leading axis of ``B`` runs) on every test set.

    ``sets``: ``{name: (n, task_dim) tasks}`` in order; set ``i`` uses key ``i`` of
    ``split(PRNGKey(seed), len(sets))``. Returns ``{name: (returns (B, n) float64, successes
    (B, n) bool)}``.
    """
    keys = jax.random.split(jax.random.PRNGKey(seed), len(sets))
    out = {}
    for key, (name, tasks) in zip(keys, sets.items(), strict=True):
        ret, success = _evaluate_stack(
            params, jnp.asarray(tasks, jnp.float32), key, env_params, float(gamma)
        )
        out[name] = (np.asarray(ret, np.float64), np.asarray(success, bool))
    return out


def results(
    evaluated: dict[str, tuple[np.ndarray, np.ndarray]],
    run: int,
    *,
    prefix: str = "success_rate",
    return_name: str = "mean_discounted_return",
) -> SuccessEvaluation:
    """Run ``run``'s row of :func:`evaluate_batch`'s output as a :class:`SuccessEvaluation`
    (what the SB3 path's evaluator returns, so the same ``evaluation.csv`` columns follow)."""
    per_set = {
        name: EvaluationResult(
            returns=ret[run], mastered=np.zeros(ret.shape[1], bool), successes=success[run]
        )
        for name, (ret, success) in evaluated.items()
    }
    return SuccessEvaluation(per_set, prefix=prefix, return_name=return_name)
