"""PPO in JAX for the point mass (:mod:`spalp.envs.point_mass_jax`), CleanRL / PureJaxRL style.

The learning core of the ``jax-ppo`` student (#21 item 1); not yet behind ``spalp train``. Needs
the ``jax`` extra (jax, jaxlib, optax). It follows Stable-Baselines3's ``PPO("MlpPolicy")``
with the point mass's reference settings (:class:`PPOConfig`'s defaults): separate [64, 64]
tanh actor and critic, orthogonal init (gain sqrt(2), 0.01 for the action mean, 1 for the
value), a state-independent log-std (init 0), Adam (eps 1e-5), no grad clipping, the clipped
objective, GAE, advantages normalised per minibatch (unbiased std, as torch's), and the value
loss ``vf_coef * mean((V - R)^2)``: SB3's ``F.mse_loss``, without a factor 0.5.

Tasks and the teacher (numpy, on the host) meet the jitted loop between rollouts:

* Before a rollout, the host draws ``task_queue`` tasks (64 by default) with
  ``teacher.sample_batch``. Envs that end an episode take the next queued task (in env order
  within a step). A rollout that would start more episodes than the queue holds is not kept: the
  host draws as many tasks again (the queue doubles) and reruns it from the same state and key,
  so a rollout always equals the one a large enough queue drawn at once would give. The draws
  left over are discarded, their random draws consumed: the teacher's stream is not the one of
  single ``sample`` calls (SB3's path draws one task ahead per worker). Point-mass rollouts of
  2048 steps end 20 to 50 episodes, so the queue rarely grows; drawing the ``n_envs * n_steps``
  tasks a rollout could start at most (what this path did at first) took most of the host's
  time.
* The first tasks (one per env) are drawn with ``sample_batch(n_envs)`` before the first
  rollout; episodes run on across rollouts.
* After the rollout, ``teacher.update_batch`` gets every episode that ended in it, in
  completion order (by step, then by env), with the exact float64 task drawn, its discounted
  return (``teacher_gamma``, 0.95: the profile's teacher return; summed in float32) and
  ``{"success": is_success}`` of its last step.
* What lags: every task of a rollout is drawn before any of its episodes is fed back, so the
  teacher sees results up to ``n_steps`` env steps (one rollout) late, and a task may be drawn
  up to one rollout before its episode starts.

The time limit (100 steps): by default a terminal state, no bootstrap (the reference's PPO2).
``bootstrap_truncation=True`` adds ``gamma * V(s_T)`` to the last reward of a truncated
episode, which is what SB3's PPO does (``collect_rollouts`` in
``stable_baselines3/common/on_policy_algorithm.py`` adds ``gamma * V(terminal_observation)``
where ``info["TimeLimit.truncated"]``). Crashes are always terminal.

Every random choice comes from ``jax.random.PRNGKey(seed)`` (split per iteration) and the
teacher's own generator: the same seed gives the same parameters, bit for bit on CPU.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from spalp.envs import point_mass_jax as pmj
from spalp.schema import check_int
from spalp.teachers._checks import get_bool, get_real

__all__ = [
    "Batch",
    "PPOConfig",
    "Runner",
    "finished_episodes",
    "gae",
    "grow_queue",
    "init_params",
    "make_optimizer",
    "policy",
    "ppo_loss",
    "rollout",
    "start",
    "train",
    "update",
    "value",
]

ACTION_SIZE = 2
LOG_2PI = math.log(2.0 * math.pi)


@jax.tree_util.register_static
@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO's settings (static under jit; a new value recompiles). ``n_steps`` is per env, a
    minibatch holds ``n_steps * n_envs / n_minibatches`` transitions (64 by default, SB3's
    ``batch_size``). ``max_grad_norm=None``: no clipping. ``task_queue``: tasks drawn before
    each rollout (doubled while a rollout needs more; see the module docstring)."""

    n_steps: int = 2048
    n_envs: int = 1
    n_epochs: int = 8
    n_minibatches: int = 32
    gamma: float = 0.95
    gae_lambda: float = 0.99
    clip_range: float = 0.2
    vf_coef: float = 1.0
    ent_coef: float = 0.0
    learning_rate: float = 2.5e-4
    adam_eps: float = 1e-5
    max_grad_norm: float | None = None
    hidden: tuple[int, ...] = (64, 64)
    normalize_advantage: bool = True
    bootstrap_truncation: bool = False
    teacher_gamma: float = 0.95
    task_queue: int = 64

    def __post_init__(self) -> None:
        for name in ("n_steps", "n_envs", "n_epochs", "n_minibatches", "task_queue"):
            object.__setattr__(self, name, check_int(f"PPOConfig.{name}", getattr(self, name)))
        values = dataclasses.asdict(self)
        for name in ("gamma", "gae_lambda", "clip_range", "vf_coef", "ent_coef",
                     "learning_rate", "adam_eps", "teacher_gamma"):  # fmt: skip
            number = get_real(values, name, where="PPOConfig")
            if not math.isfinite(number) or number < 0:
                raise ValueError(f"PPOConfig.{name} must be a finite number >= 0, got {number!r}")
            object.__setattr__(self, name, number)
        for name in ("normalize_advantage", "bootstrap_truncation"):
            object.__setattr__(self, name, get_bool(values, name, where="PPOConfig"))
        if self.max_grad_norm is not None:
            norm = get_real(values, "max_grad_norm", where="PPOConfig")
            if not norm > 0:
                raise ValueError(f"PPOConfig.max_grad_norm must be > 0 or None, got {norm!r}")
            object.__setattr__(self, "max_grad_norm", norm)
        hidden = tuple(check_int("PPOConfig.hidden[]", h) for h in self.hidden)
        object.__setattr__(self, "hidden", hidden)
        if self.batch_size % self.n_minibatches:
            raise ValueError(
                f"PPOConfig: n_steps * n_envs = {self.batch_size} is not divisible by "
                f"n_minibatches = {self.n_minibatches}"
            )

    @property
    def batch_size(self) -> int:
        """Transitions per rollout, ``n_steps * n_envs``."""
        return self.n_steps * self.n_envs


# --------------------------------------------------------------------------- networks
def _dense(key: jax.Array, n_in: int, n_out: int, gain: float) -> dict[str, jax.Array]:
    weight = jax.nn.initializers.orthogonal(gain)(key, (n_in, n_out), jnp.float32)
    return {"w": weight, "b": jnp.zeros((n_out,), jnp.float32)}


def _mlp_init(key: jax.Array, sizes: list[int], out_gain: float) -> list[dict[str, jax.Array]]:
    keys = jax.random.split(key, len(sizes) - 1)
    last = len(sizes) - 2
    return [
        _dense(k, n_in, n_out, out_gain if i == last else math.sqrt(2.0))
        for i, (k, n_in, n_out) in enumerate(zip(keys, sizes[:-1], sizes[1:], strict=True))
    ]


def _mlp(layers: list[dict[str, jax.Array]], x: jax.Array) -> jax.Array:
    for layer in layers[:-1]:
        x = jnp.tanh(x @ layer["w"] + layer["b"])
    return x @ layers[-1]["w"] + layers[-1]["b"]


def init_params(key: jax.Array, obs_size: int, config: PPOConfig) -> dict[str, Any]:
    """``{"actor": [...], "critic": [...], "log_std": (2,)}``: orthogonal weights, zero biases."""
    k_actor, k_critic = jax.random.split(key)
    sizes = [obs_size, *config.hidden]
    return {
        "actor": _mlp_init(k_actor, [*sizes, ACTION_SIZE], 0.01),
        "critic": _mlp_init(k_critic, [*sizes, 1], 1.0),
        "log_std": jnp.zeros((ACTION_SIZE,), jnp.float32),
    }


def policy(params: dict[str, Any], obs: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The Gaussian policy at ``obs`` (``(..., obs_size)``): ``(mean, log_std)``."""
    mean = _mlp(params["actor"], obs)
    return mean, jnp.broadcast_to(params["log_std"], mean.shape)


def value(params: dict[str, Any], obs: jax.Array) -> jax.Array:
    """The critic's value of ``obs``, shape ``obs.shape[:-1]``."""
    return _mlp(params["critic"], obs)[..., 0]


def _log_prob(action: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * LOG_2PI, axis=-1)


# --------------------------------------------------------------------------- rollout
class Runner(NamedTuple):
    """What goes on across rollouts: the envs, their last observations, the running discounted
    returns (``ret``, ``discount`` = ``teacher_gamma ** t``) and each env's task ticket (the
    number of its episode in start order, which the host maps to the task it drew)."""

    env: pmj.EnvState
    obs: jax.Array
    ret: jax.Array
    discount: jax.Array
    ticket: jax.Array


class Batch(NamedTuple):
    """A rollout's transitions, ``(n_steps, n_envs, ...)``."""

    obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array  # with gamma * V(s_T) added on truncation under bootstrap_truncation
    done: jax.Array


def start(tasks: np.ndarray, env_params: pmj.EnvParams) -> Runner:
    """The runner with env ``i`` at the start of an episode on ``tasks[i]`` (ticket ``i``)."""
    tasks = jnp.asarray(tasks, jnp.float32)
    n = tasks.shape[0]
    keys = jax.random.split(jax.random.PRNGKey(0), n)  # reset ignores its key
    obs, env = jax.vmap(pmj.reset, in_axes=(0, 0, None))(keys, tasks, env_params)
    ones = jnp.ones((n,), jnp.float32)
    return Runner(env, obs, 0 * ones, ones, jnp.arange(n, dtype=jnp.int32))


def _rollout_step(params, runner, queue, base, pos, key, config, env_params):
    """One step of every env; returns the new runner, queue position, transition, episodes."""
    k_act, k_env = jax.random.split(key)
    obs_before = runner.obs
    mean, log_std = policy(params, obs_before)
    action = mean + jnp.exp(log_std) * jax.random.normal(k_act, mean.shape)
    env_keys = jax.random.split(k_env, config.n_envs)
    step = jax.vmap(pmj.step, in_axes=(0, 0, 0, None))
    obs, env, reward, terminated, truncated, info = step(env_keys, runner.env, action, env_params)
    done = terminated | truncated
    train_reward = reward
    if config.bootstrap_truncation:
        train_reward = reward + config.gamma * jnp.where(truncated, value(params, obs), 0.0)
    ret = runner.ret + runner.discount * reward
    # Envs that ended an episode start the next queued tasks, in env order.
    index = jnp.clip(pos + jnp.cumsum(done) - 1, 0, queue.shape[0] - 1)
    new_obs, new_env = jax.vmap(pmj.reset, in_axes=(0, 0, None))(env_keys, queue[index], env_params)

    def pick(new: jax.Array, old: jax.Array) -> jax.Array:
        return jnp.where(done.reshape(done.shape + (1,) * (new.ndim - 1)), new, old)

    episodes = {"done": done, "ticket": runner.ticket, "ret": ret, "success": info["is_success"]}
    runner = Runner(
        env=jax.tree_util.tree_map(pick, new_env, env),
        obs=pick(new_obs, obs),
        ret=jnp.where(done, 0.0, ret),
        discount=jnp.where(done, 1.0, runner.discount * config.teacher_gamma),
        ticket=jnp.where(done, base + index, runner.ticket).astype(jnp.int32),
    )
    transition = Batch(
        obs=obs_before,
        action=action,
        log_prob=_log_prob(action, mean, log_std),
        value=value(params, obs_before),
        reward=train_reward,
        done=done,
    )
    return runner, pos + jnp.sum(done), transition, episodes


@jax.jit
def rollout(
    params: dict[str, Any],
    runner: Runner,
    queue: jax.Array,
    base: jax.Array,
    key: jax.Array,
    config: PPOConfig,
    env_params: pmj.EnvParams,
) -> tuple[Runner, Batch, jax.Array, dict[str, jax.Array], jax.Array]:
    """``config.n_steps`` steps of the ``n_envs`` envs (``lax.scan``), auto-resetting on
    ``queue`` (``(q, task_dim)``; the episode started on ``queue[j]`` gets ticket
    ``base + j``).

    Returns ``(runner, batch, last_value, episodes, used)``: ``episodes`` holds
    ``(n_steps, n_envs)`` arrays ``done``, ``ticket``, ``ret`` (discounted return) and
    ``success``, in completion order when flattened row-major; ``used`` is the number of
    queued tasks started.
    """

    def body(carry, step_key):
        runner, pos = carry
        runner, pos, transition, episodes = _rollout_step(
            params, runner, queue, base, pos, step_key, config, env_params
        )
        return (runner, pos), (transition, episodes)

    keys = jax.random.split(key, config.n_steps)
    (runner, used), (batch, episodes) = jax.lax.scan(body, (runner, jnp.int32(0)), keys)
    return runner, batch, value(params, runner.obs), episodes, used


def gae(
    rewards: jax.Array,
    values: jax.Array,
    dones: jax.Array,
    last_value: jax.Array,
    gamma: float,
    gae_lambda: float,
) -> tuple[jax.Array, jax.Array]:
    """Generalised advantage estimation over ``(T, ...)`` arrays, as SB3's
    ``compute_returns_and_advantage``: ``dones[t]`` means transition ``t`` ended its episode
    (no bootstrap from ``t + 1``); ``last_value`` is ``V`` of the observation after step
    ``T - 1``. Returns ``(advantages, returns)``, ``returns = advantages + values``."""
    next_values = jnp.concatenate([values[1:], last_value[None]], axis=0)
    live = 1.0 - dones.astype(values.dtype)
    deltas = rewards + gamma * next_values * live - values

    def body(advantage, inputs):
        delta, alive = inputs
        advantage = delta + gamma * gae_lambda * alive * advantage
        return advantage, advantage

    _, advantages = jax.lax.scan(body, jnp.zeros_like(last_value), (deltas, live), reverse=True)
    return advantages, advantages + values


# --------------------------------------------------------------------------- update
def ppo_loss(
    params: dict[str, Any], minibatch: dict[str, jax.Array], config: PPOConfig
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """SB3's PPO loss of a minibatch (``obs``, ``action``, ``log_prob``, ``advantage``,
    ``return``): ``policy_loss + ent_coef * entropy_loss + vf_coef * value_loss``."""
    mean, log_std = policy(params, minibatch["obs"])
    ratio = jnp.exp(_log_prob(minibatch["action"], mean, log_std) - minibatch["log_prob"])
    advantage = minibatch["advantage"]
    if config.normalize_advantage and advantage.shape[0] > 1:
        advantage = (advantage - advantage.mean()) / (advantage.std(ddof=1) + 1e-8)
    clipped = jnp.clip(ratio, 1.0 - config.clip_range, 1.0 + config.clip_range)
    policy_loss = -jnp.mean(jnp.minimum(advantage * ratio, advantage * clipped))
    value_loss = jnp.mean((minibatch["return"] - value(params, minibatch["obs"])) ** 2)
    entropy = jnp.sum(log_std + 0.5 + 0.5 * LOG_2PI, axis=-1)
    entropy_loss = -jnp.mean(entropy)
    loss = policy_loss + config.ent_coef * entropy_loss + config.vf_coef * value_loss
    aux = {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": -entropy_loss}
    return loss, aux


def make_optimizer(config: PPOConfig) -> optax.GradientTransformation:
    """Adam (``eps=adam_eps``), after global-norm clipping where ``max_grad_norm`` is set."""
    adam = optax.adam(config.learning_rate, eps=config.adam_eps)
    if config.max_grad_norm is None:
        return adam
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), adam)


@jax.jit
def update(
    params: dict[str, Any],
    opt_state: Any,
    batch: Batch,
    last_value: jax.Array,
    key: jax.Array,
    config: PPOConfig,
) -> tuple[dict[str, Any], Any, dict[str, jax.Array]]:
    """GAE on ``batch``, then ``n_epochs`` passes over it in ``n_minibatches`` shuffled
    minibatches (a permutation per epoch from ``key``). Returns the new parameters and
    optimiser state and the last minibatch's losses."""
    advantage, returns = gae(batch.reward, batch.value, batch.done, last_value,
                             config.gamma, config.gae_lambda)  # fmt: skip
    flat = lambda x: x.reshape((config.batch_size, *x.shape[2:]))  # noqa: E731
    data = {"obs": flat(batch.obs), "action": flat(batch.action),
            "log_prob": flat(batch.log_prob), "advantage": flat(advantage),
            "return": flat(returns)}  # fmt: skip
    optimizer = make_optimizer(config)
    grad_fn = jax.value_and_grad(ppo_loss, has_aux=True)

    def minibatch_step(carry, minibatch):
        params, opt_state = carry
        (_, aux), grads = grad_fn(params, minibatch, config)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), aux

    def epoch(carry, epoch_key):
        order = jax.random.permutation(epoch_key, config.batch_size)
        shape = (config.n_minibatches, config.batch_size // config.n_minibatches)
        minibatches = jax.tree_util.tree_map(lambda x: x[order].reshape(shape + x.shape[1:]), data)
        return jax.lax.scan(minibatch_step, carry, minibatches)

    keys = jax.random.split(key, config.n_epochs)
    (params, opt_state), aux = jax.lax.scan(epoch, (params, opt_state), keys)
    return params, opt_state, jax.tree_util.tree_map(lambda x: x[-1, -1], aux)


# --------------------------------------------------------------------------- host loop
def grow_queue(queue: np.ndarray, teacher: Any) -> np.ndarray:
    """``queue`` followed by as many new draws of ``teacher`` (the queue doubles)."""
    return np.concatenate([queue, teacher.sample_batch(len(queue))])


def finished_episodes(
    episodes: dict[str, Any], in_flight: dict[int, np.ndarray], task_dim: int
) -> dict[str, np.ndarray]:
    """The episodes of a rollout's ``episodes`` arrays that ended, in completion order (by step,
    then env): ``tasks`` (float64 ``(n, task_dim)``, popped from ``in_flight`` by ticket),
    ``returns`` (float64 ``(n,)``, discounted) and ``success`` (bool ``(n,)``)."""
    done = np.asarray(episodes["done"]).reshape(-1)
    tickets = np.asarray(episodes["ticket"]).reshape(-1)[done]
    tasks = np.array([in_flight.pop(int(t)) for t in tickets], np.float64)
    return {
        "tasks": tasks.reshape(len(tickets), task_dim),
        "returns": np.asarray(episodes["ret"], np.float64).reshape(-1)[done],
        "success": np.asarray(episodes["success"]).reshape(-1)[done],
    }


def _feed_teacher(teacher: Any, episodes: dict[str, Any], in_flight: dict[int, np.ndarray]) -> dict:
    """Hand the rollout's finished episodes to ``teacher.update_batch`` in completion order."""
    done = finished_episodes(episodes, in_flight, teacher.task_space.dim)
    returns, success = done["returns"], done["success"]
    teacher.update_batch(done["tasks"], returns, [{"success": bool(s)} for s in success])
    return {
        "n_episodes": len(returns),
        "mean_return": float(returns.mean()) if len(returns) else float("nan"),
        "success_rate": float(success.mean()) if len(returns) else float("nan"),
    }


def train(
    teacher: Any,
    *,
    total_steps: int,
    seed: int,
    n_envs: int = 1,
    config: PPOConfig | None = None,
    env_params: pmj.EnvParams | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """PPO on the JAX point mass with ``teacher`` choosing the tasks (see the module docstring).

    Runs ``ceil(total_steps / (n_steps * n_envs))`` iterations (rollout, teacher update, PPO
    update), as SB3's ``learn``; ``config`` defaults to :class:`PPOConfig` with ``n_envs``
    (a given ``config`` must agree on ``n_envs``). Returns ``(params, history)``: one dict per
    iteration with ``steps`` (env steps so far), ``n_episodes`` (finished in the rollout),
    ``mean_return`` (their mean discounted return), ``success_rate`` and the last losses.
    """
    total_steps = check_int("total_steps", total_steps)
    seed = check_int("seed", seed, ge=0)
    config = PPOConfig(n_envs=n_envs) if config is None else config
    if config.n_envs != check_int("n_envs", n_envs):
        raise ValueError(f"n_envs = {n_envs} but config.n_envs = {config.n_envs}")
    env_params = pmj.EnvParams() if env_params is None else env_params
    if teacher.task_space.dim != env_params.task_dim:
        raise ValueError(f"the teacher's tasks have {teacher.task_space.dim} dimensions, the "
                         f"env's {env_params.task_dim}")  # fmt: skip
    key, init_key = jax.random.split(jax.random.PRNGKey(seed))
    params = init_params(init_key, pmj.observation_size(env_params), config)
    opt_state = make_optimizer(config).init(params)
    first = teacher.sample_batch(config.n_envs)
    in_flight = dict(enumerate(first))
    runner, started = start(first, env_params), config.n_envs
    history = []
    for _ in range(math.ceil(total_steps / config.batch_size)):
        key, k_rollout, k_update = jax.random.split(key, 3)
        queue = teacher.sample_batch(config.task_queue)
        while True:  # rerun with a doubled queue while the rollout needs more tasks
            runner_out, batch, last_value, episodes, used = rollout(
                params, runner, jnp.asarray(queue, jnp.float32), jnp.int32(started), k_rollout,
                config, env_params,
            )  # fmt: skip
            used = int(used)
            if used <= len(queue):
                break
            queue = grow_queue(queue, teacher)
        runner = runner_out
        in_flight.update(zip(range(started, started + used), queue[:used], strict=True))
        started += used
        record = _feed_teacher(teacher, episodes, in_flight)
        params, opt_state, losses = update(params, opt_state, batch, last_value, k_update, config)
        record["steps"] = (len(history) + 1) * config.batch_size
        record.update({name: float(v) for name, v in losses.items()})
        history.append(record)
    return params, history
