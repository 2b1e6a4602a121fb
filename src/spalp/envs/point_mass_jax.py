"""Klink et al.'s contextual point mass in JAX: a functional, gymnax-style twin of
``spalp/PointMass-v0`` (:mod:`spalp.envs.point_mass`) for jitted, vmapped rollouts.

Needs the ``jax`` extra; ``import spalp.envs`` does not import this module (import
``spalp.envs.point_mass_jax`` explicitly). The dynamics, bounds and constants are those of
:mod:`spalp.envs.point_mass` (imported from there, one source of truth): given the same noise,
every step equals the numpy env's up to float32 rounding (numpy integrates in float64, this
module in float32, JAX's default), which ``tests/test_point_mass_jax.py`` checks over random
tasks and actions.

Functions (all jittable and vmappable; ``params`` is static, see :class:`EnvParams`)::

    obs, state = reset(key, task, params)
    obs, state, reward, terminated, truncated, info = step(key, state, action, params)
    obs, state, reward, terminated, truncated, info = step_with_noise(state, action, noise, params)

``step`` draws the dynamics noise from ``key`` (:func:`sample_noise`) and calls
``step_with_noise``, which takes the noise explicitly (to replay the numpy env's draws).

Tasks in the jitted path: JAX cannot raise on traced values, so :func:`reset` clips the task to
the bounds (:data:`~spalp.envs.point_mass.TASK_SPACE`, or ``TASK_SPACE_2D`` without friction)
and does not check it otherwise (a NaN stays NaN). Check tasks on the host with
:func:`check_task`, which raises the numpy env's ``ValueError``.

A finished episode (``state.done``) is not stepped further: ``step`` returns it unchanged with
reward 0 and ``terminated``, ``truncated`` and ``is_success`` False; reset it (for a batch,
select with ``jnp.where`` on ``state.done``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from numpy.typing import ArrayLike

from spalp.envs.point_mass import (
    ACTION_GAIN,
    ACTION_LIMIT,
    DT,
    GOAL,
    MAX_EPISODE_STEPS,
    N_SUBSTEPS,
    NOISE_STD,
    POSITION_LIMIT,
    REWARD_DECAY,
    START,
    SUCCESS_DISTANCE,
    task_space,
)
from spalp.schema import check_int

__all__ = [
    "EnvParams",
    "EnvState",
    "check_task",
    "observation_size",
    "reset",
    "sample_noise",
    "step",
    "step_with_noise",
]


@jax.tree_util.register_static
@dataclasses.dataclass(frozen=True)
class EnvParams:
    """Static settings of the env (hashable; a pytree without leaves, so it passes through
    ``jax.jit`` and ``jax.vmap`` as a constant; a new value recompiles).

    with_friction: 3-D tasks ``(gate_position, gate_width, friction)`` (default) or 2-D ones
        ``(gate_position, gate_width)`` with friction 0.
    observe_task: append the task to the observation (default True).
    max_episode_steps: the episode is truncated after this many steps (100, as registered).
    """

    with_friction: bool = True
    observe_task: bool = True
    max_episode_steps: int = MAX_EPISODE_STEPS

    def __post_init__(self) -> None:
        for name in ("with_friction", "observe_task"):
            flag = getattr(self, name)
            if not isinstance(flag, bool | np.bool_):
                raise ValueError(f"EnvParams.{name} must be True or False, got {flag!r}")
            object.__setattr__(self, name, bool(flag))
        steps = check_int("EnvParams.max_episode_steps", self.max_episode_steps, ge=1)
        object.__setattr__(self, "max_episode_steps", steps)

    @property
    def task_dim(self) -> int:
        """2 or 3: the task's length."""
        return 3 if self.with_friction else 2


class EnvState(NamedTuple):
    """The state of one episode (a pytree of float32/int32/bool arrays; batch them with vmap).

    position: ``(2,)`` float32, ``(x, y)`` in m.
    velocity: ``(2,)`` float32, ``(vx, vy)`` in m/s.
    time: int32 scalar, env steps taken in this episode.
    done: bool scalar, the episode has ended (crash or time limit).
    task: ``(task_dim,)`` float32, the episode's task (clipped to the bounds).
    """

    position: jax.Array
    velocity: jax.Array
    time: jax.Array
    done: jax.Array
    task: jax.Array


def observation_size(params: EnvParams) -> int:
    """Length of the observation: 4, plus the task's length with ``observe_task``."""
    return 4 + (params.task_dim if params.observe_task else 0)


def check_task(task: ArrayLike, params: EnvParams | None = None) -> np.ndarray:
    """Host-side check of a task (not jittable): returns it as a float64 array, or raises the
    numpy env's ``ValueError`` for a wrong shape, a non-finite or an out-of-bounds value."""
    params = EnvParams() if params is None else params
    return task_space(params.task_dim).check(task)


def _observation(state: EnvState, params: EnvParams) -> jax.Array:
    """``(x, vx, y, vy)`` and, with ``observe_task``, the task: float32, shape
    ``(observation_size(params),)``."""
    parts = [state.position[0:1], state.velocity[0:1], state.position[1:2], state.velocity[1:2]]
    if params.observe_task:
        parts.append(state.task)
    return jnp.concatenate(parts).astype(jnp.float32)


def _distance(position: jax.Array) -> jax.Array:
    """Distance (m) from ``position`` (``(2,)``) to the goal, a float32 scalar."""
    return jnp.hypot(position[0] - GOAL[0], position[1] - GOAL[1])


def reset(key: jax.Array, task: ArrayLike, params: EnvParams) -> tuple[jax.Array, EnvState]:
    """Start an episode at rest at the start ``(0, 3)`` with ``task`` (``(task_dim,)``).

    ``key`` is unused (the start is deterministic) and kept for the gymnax signature. The task
    is clipped to the bounds and not checked otherwise (see :func:`check_task`).
    Returns ``(obs, state)``.
    """
    del key
    space = task_space(params.task_dim)
    task = jnp.asarray(task, dtype=jnp.float32)
    if task.shape != (params.task_dim,):  # shapes are static: this check works under jit
        raise ValueError(f"task must have shape ({params.task_dim},), got {task.shape}")
    low = jnp.asarray(space.low, dtype=jnp.float32)
    high = jnp.asarray(space.high, dtype=jnp.float32)
    x, vx, y, vy = START
    state = EnvState(
        position=jnp.array([x, y], dtype=jnp.float32),
        velocity=jnp.array([vx, vy], dtype=jnp.float32),
        time=jnp.zeros((), dtype=jnp.int32),
        done=jnp.zeros((), dtype=bool),
        task=jnp.clip(task, low, high),
    )
    return _observation(state, params), state


def sample_noise(key: jax.Array) -> jax.Array:
    """The acceleration noise of one env step: ``(N_SUBSTEPS, 2)`` float32, N(0, 0.05^2)
    (m/s^2), row ``i`` holding substep ``i``'s ``(x, y)`` noise."""
    return NOISE_STD * jax.random.normal(key, (N_SUBSTEPS, 2), dtype=jnp.float32)


def _substep(
    carry: tuple[jax.Array, ...], eps: jax.Array, gate: tuple[jax.Array, ...]
) -> tuple[tuple[jax.Array, ...], None]:
    """One explicit-Euler substep of ``DT`` s, as ``PointMassEnv._substeps`` does it.

    ``carry = (x, vx, y, vy, crashed, ax, ay)`` (float32 scalars, ``crashed`` bool; ``ax, ay``
    already scaled by the gain), ``eps = (ex, ey)``, ``gate = (position, half_width,
    friction)``. Once crashed, the state is left alone (the remaining substeps are skipped).
    """
    x, vx, y, vy, crashed, ax, ay = carry
    position, half, friction = gate
    nx = x + DT * vx
    ny = y + DT * vy
    nvx = vx + DT * (ax - friction * vx + eps[0])
    nvy = vy + DT * (ay - friction * vy + eps[1])
    nx = jnp.clip(nx, -POSITION_LIMIT, POSITION_LIMIT)
    ny = jnp.clip(ny, -POSITION_LIMIT, POSITION_LIMIT)
    crosses = ((y >= 0.0) & (ny < 0.0)) | ((y <= 0.0) & (ny > 0.0))
    denominator = jnp.where(crosses, y - ny, 1.0)  # no 0/0 where it does not cross
    x_cross = x + (nx - x) * (y / denominator)
    hit = crosses & (jnp.abs(x_cross - position) > half) & ~crashed
    zero = jnp.zeros_like(x)
    new = (
        jnp.where(hit, x_cross, nx),
        jnp.where(hit, zero, nvx),
        jnp.where(hit, zero, ny),
        jnp.where(hit, zero, nvy),
    )
    old = (x, vx, y, vy)
    x, vx, y, vy = (jnp.where(crashed, o, n) for o, n in zip(old, new, strict=True))
    return (x, vx, y, vy, crashed | hit, ax, ay), None


def step_with_noise(
    state: EnvState, action: ArrayLike, noise: ArrayLike, params: EnvParams
) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, dict[str, jax.Array]]:
    """One env step (0.1 s) with the given dynamics noise.

    action: ``(2,)``, the force ``(ax, ay)``, clipped to ``[-10, 10]`` (not checked: a NaN
        propagates).
    noise: ``(N_SUBSTEPS, 2)``, the acceleration noise (m/s^2) of each substep, already scaled
        (N(0, 0.05^2) in :func:`step`); the numpy env's ``NOISE_STD * standard_normal(20)``
        reshaped to ``(10, 2)`` replays its step.

    Returns ``(obs, state, reward, terminated, truncated, info)``: reward ``exp(-0.6 d)``
    (float32, ``d`` the distance to the goal after the step), ``terminated`` on a crash,
    ``truncated`` at ``params.max_episode_steps`` (not on a crash), ``info`` with
    ``"is_success"`` (``d < 0.25``), ``"distance"`` (m) and ``"crashed"``. A finished state is
    returned unchanged (reward 0, flags False).
    """
    action = jnp.clip(jnp.asarray(action, dtype=jnp.float32), -ACTION_LIMIT, ACTION_LIMIT)
    noise = jnp.asarray(noise, dtype=jnp.float32)
    if action.shape != (2,) or noise.shape != (N_SUBSTEPS, 2):
        raise ValueError(
            f"action must have shape (2,) and noise ({N_SUBSTEPS}, 2), "
            f"got {action.shape} and {noise.shape}"
        )
    ax, ay = ACTION_GAIN * action[0], ACTION_GAIN * action[1]
    task = state.task
    friction = task[2] if params.with_friction else jnp.zeros((), dtype=jnp.float32)
    gate = (task[0], 0.5 * task[1], friction)
    (x, y), (vx, vy) = state.position, state.velocity
    carry = (x, vx, y, vy, jnp.zeros((), dtype=bool), ax, ay)
    (x, vx, y, vy, crashed, _, _), _ = jax.lax.scan(
        lambda c, eps: _substep(c, eps, gate), carry, noise
    )
    time = state.time + 1
    truncated = ~crashed & (time >= params.max_episode_steps)
    stepped = EnvState(
        position=jnp.stack([x, y]),
        velocity=jnp.stack([vx, vy]),
        time=time,
        done=crashed | truncated,
        task=task,
    )
    was_done = state.done
    new_state = jax.tree_util.tree_map(
        lambda old, new: jnp.where(was_done, old, new), state, stepped
    )
    distance = _distance(new_state.position)
    reward = jnp.where(was_done, 0.0, jnp.exp(-REWARD_DECAY * distance)).astype(jnp.float32)
    terminated = crashed & ~was_done
    truncated = truncated & ~was_done
    info = {
        "is_success": (distance < SUCCESS_DISTANCE) & ~was_done,
        "distance": distance,
        "crashed": terminated,
    }
    return _observation(new_state, params), new_state, reward, terminated, truncated, info


def step(
    key: jax.Array, state: EnvState, action: ArrayLike, params: EnvParams
) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
    """One env step with noise drawn from ``key`` (:func:`sample_noise`); see
    :func:`step_with_noise` for the arguments and what it returns."""
    return step_with_noise(state, action, sample_noise(key), params)
