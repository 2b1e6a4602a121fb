"""The iteration loop of a batch of ``jax-ppo`` runs (:mod:`spalp.rl.jax_runs`), read top to
bottom: :func:`run_batch` -> :func:`_iteration` (queues, rollout, teacher feed, update) ->
:func:`_evaluate_and_checkpoint`.

A student's state is one pytree ``{"params", "opt_state", "runner", "key"}``; a batch stacks its
runs' states along a leading axis of ``width`` (padded by repeating the last run).
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from spalp._progress import progress_bar
from spalp.envs import point_mass_jax as pmj
from spalp.records import CHECKPOINTS
from spalp.rl import jax_eval, jax_ppo
from spalp.rl.jax_checkpoints import write_checkpoint
from spalp.rl.jax_records import VALUE_TEACHERS, RunState, write_history
from spalp.rl.profiles import get_profile

__all__ = ["new_student", "run_batch"]

ENV_PARAMS = pmj.EnvParams()


def new_student(seed: int, first_tasks: np.ndarray, cfg: jax_ppo.PPOConfig) -> dict[str, Any]:
    """A fresh run's state (host arrays): the keys as :func:`spalp.rl.jax_ppo.train` splits
    them, the initial parameters and Adam state, the envs started on ``first_tasks``."""
    key, init_key = jax.random.split(jax.random.PRNGKey(seed))
    params = jax_ppo.init_params(init_key, pmj.observation_size(ENV_PARAMS), cfg)
    opt_state = jax_ppo.make_optimizer(cfg).init(params)
    runner = jax_ppo.start(np.asarray(first_tasks), ENV_PARAMS)
    state = {"params": params, "opt_state": opt_state, "runner": runner, "key": key}
    return jax.device_get(state)


def _stack(states: list[Any], width: int) -> Any:
    padded = states + [states[-1]] * (width - len(states))
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *padded)


def _row(stacked: Any, i: int) -> Any:
    return jax.tree_util.tree_map(lambda x: np.asarray(x[i]), stacked)


def _pad(arrays: list[np.ndarray], width: int) -> np.ndarray:
    return np.stack(arrays + [arrays[-1]] * (width - len(arrays)))


def _even(queues: list[np.ndarray]) -> list[np.ndarray]:
    """The queues extended to the longest one's length by repeating their last task (a run
    never starts those: its rollout is rerun when it would)."""
    size = max(len(q) for q in queues)
    return [np.concatenate([q, np.repeat(q[-1:], size - len(q), axis=0)]) for q in queues]


@partial(jax.jit, static_argnames=("config",))
def _rollout(params, runner, queue, base, key, config):
    split = jax.vmap(lambda k: jax.random.split(k, 3))(key)
    key, k_roll, k_update = split[:, 0], split[:, 1], split[:, 2]
    out = jax.vmap(jax_ppo.rollout, in_axes=(0, 0, 0, 0, 0, None, None))(
        params, runner, queue, base, k_roll, config, ENV_PARAMS
    )
    return key, k_update, out


@partial(jax.jit, static_argnames=("config",))
def _update(params, opt_state, batch, last_value, key, config):
    return jax.vmap(jax_ppo.update, in_axes=(0, 0, 0, 0, 0, None))(
        params, opt_state, batch, last_value, key, config
    )


@jax.jit
def _first_values(params, tasks):
    """The critic's value of the first observation of an episode on each task, ``(B, n)``."""

    def one(p, t):
        obs, _ = jax.vmap(pmj.reset, in_axes=(None, 0, None))(jax.random.PRNGKey(0), t, ENV_PARAMS)
        return jax_ppo.value(p, obs)

    return jax.vmap(one)(params, tasks)


def run_batch(runs: list[RunState], students: list[Any], start: int, s: Any, sets: dict) -> None:
    """Train the batch from env step ``start`` to ``s.steps``."""
    state = _stack(students, s.width)
    per_iteration = s.cfg.batch_size
    bar = progress_bar(
        s.steps // per_iteration, s.progress, initial=start // per_iteration,
        desc=f"jax-ppo batch {s.label} ({len(runs)} runs)", unit="it",
    )  # fmt: skip
    try:
        for it in range(start // per_iteration, s.steps // per_iteration):
            state = _iteration(state, runs, s, it)
            step = (it + 1) * per_iteration
            if step % s.eval_every == 0 or step == s.steps:
                _evaluate_and_checkpoint(state, runs, s, it + 1, sets)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(_postfix(runs))
    finally:
        if bar is not None:
            bar.close()


def _postfix(runs: list[RunState]) -> str:
    rows = [r.log.last_row() for r in runs]
    rates = [row["success_rate_target"] for row in rows if row is not None]
    return f"target success {np.mean(rates):.0f}% (mean of runs)" if rates else ""


def _iteration(state: Any, runs: list[RunState], s: Any, it: int) -> Any:
    """One PPO iteration of every run: queues, rollout, teachers fed, update."""
    width, cfg = s.width, s.cfg
    queues = [r.teacher.sample_batch(cfg.task_queue) for r in runs]
    bases = jnp.asarray(_pad([np.int32(r.started) for r in runs], width))
    while True:  # a run whose rollout needs more tasks doubles its queue; the batch reruns
        key, k_update, out = _rollout(
            state["params"], state["runner"], jnp.asarray(_pad(_even(queues), width), jnp.float32),
            bases, state["key"], cfg,
        )  # fmt: skip
        used = np.asarray(out[-1])
        short = [i for i, q in enumerate(queues) if used[i] > len(q)]
        if not short:
            break
        for i in short:
            queues[i] = jax_ppo.grow_queue(queues[i], runs[i].teacher)
    runner, batch, last_value, episodes, used = out
    episodes = jax.device_get(episodes)
    step = (it + 1) * cfg.batch_size
    finished = []
    for i, run in enumerate(runs):
        run.in_flight.update(zip(range(run.started, run.started + int(used[i])),
                                 queues[i][: int(used[i])], strict=True))  # fmt: skip
        run.started += int(used[i])
        run.step = step
        finished.append(_finished(run, episodes, i))
    values = _values(state["params"], runs, finished, cfg, width)
    for i, run in enumerate(runs):
        _feed(run, finished[i], None if values is None else values[i])
    params, opt_state, losses = _update(
        state["params"], state["opt_state"], batch, last_value, k_update, cfg
    )
    losses = jax.device_get(losses)
    for i, (run, done) in enumerate(zip(runs, finished, strict=True)):
        run.history.append({
            "step": float(step), "n_episodes": float(len(done["returns"])),
            "mean_return": _mean(done["returns"]), "success_rate": _mean(done["success"]),
            **{name: float(v[i]) for name, v in losses.items()},
        })  # fmt: skip
    return {"params": params, "opt_state": opt_state, "runner": runner, "key": key}


def _mean(values: np.ndarray) -> float:
    return float(np.mean(values)) if len(values) else float("nan")


def _finished(run: RunState, episodes: dict[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
    """Run ``i``'s episodes that ended in the rollout, in completion order (by step, then env)."""
    mine = {name: np.asarray(episodes[name][i]) for name in ("done", "ticket", "ret", "success")}
    return jax_ppo.finished_episodes(mine, run.in_flight, ENV_PARAMS.task_dim)


def _wants_value(run: RunState) -> bool:
    return run.teacher.name in VALUE_TEACHERS and run.settings["teacher_value"] == "critic"


def _values(params, runs, finished, cfg, width) -> np.ndarray | None:
    """The critic's first-observation values of the finished episodes of the runs whose teacher
    takes them (``None`` when no run does)."""
    if not any(_wants_value(r) for r in runs):
        return None
    size = cfg.batch_size  # at most one finished episode per transition
    tasks = [np.zeros((size, 3), np.float32) for _ in runs]
    for i, done in enumerate(finished):
        tasks[i][: len(done["tasks"])] = done["tasks"]
    return np.asarray(_first_values(params, jnp.asarray(_pad(tasks, width))), np.float64)


def _feed(run: RunState, done: dict[str, np.ndarray], values: np.ndarray | None) -> None:
    """``update_batch`` with the episodes in completion order, then ``end_iteration``."""
    infos: list[dict[str, Any]] = [{"success": bool(x)} for x in done["success"]]
    if values is not None and _wants_value(run):
        for info, v in zip(infos, values[: len(infos)], strict=False):
            info["value"] = float(v)
    run.teacher.update_batch(done["tasks"], done["returns"], infos)
    run.teacher.end_iteration()


def _evaluate_and_checkpoint(state: Any, runs: list[RunState], s: Any, it: int, sets) -> None:
    profile = get_profile("point-mass")
    evaluated = jax_eval.evaluate_batch(
        state["params"], sets, seed=s.settings["evaluation"]["seed"], env_params=ENV_PARAMS,
        gamma=profile.return_discount,
    )  # fmt: skip
    for i, run in enumerate(runs):
        run.log.append(run.step, jax_eval.results(evaluated, i, prefix=profile.rate_name))
        write_history(run)
        write_checkpoint(
            run.run_dir / CHECKPOINTS, step=run.step, iteration=it, student=_row(state, i),
            teacher=run.teacher, in_flight=run.in_flight, started=run.started,
        )  # fmt: skip
