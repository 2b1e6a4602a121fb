"""Toy-hypercube runs: a teacher picks tasks, the simulated student is :class:`HypercubeEnv`."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from spalp._progress import progress_bar
from spalp.envs.hypercube import HypercubeEnv
from spalp.experiments.runs import RunSpec, register_run_kind
from spalp.records import CURVE, TEACHER_STATE, FitLog, write_csv
from spalp.teachers import Teacher, make

__all__ = ["CURVE_EVERY", "TOY_PROFILE", "make_toy_teacher", "run_toy", "toy_options"]

#: Episodes between two points of the % mastered curve.
CURVE_EVERY = 1000
#: The toy returns rewards in [0, 1]; SPALP normalises from this range (the identity here).
TOY_REWARD_RANGE = (0.0, 1.0)


def _mastery(env: HypercubeEnv) -> float:
    """The reward above which an episode's cube counts as mastered: ``threshold / cap``."""
    return env.threshold / env.cap


def _uniform_gaussian(env: HypercubeEnv) -> tuple[list[float], list[float]]:
    """Mean and std of the uniform distribution over the task cube (the toy scores every cube
    alike): 0.5 and 1/sqrt(12) per dimension."""
    dim = env.task_space.dim
    return [0.5] * dim, [1.0 / np.sqrt(12.0)] * dim


def _corner(env: HypercubeEnv) -> tuple[list[float], list[float]]:
    """Where the easy tasks are: the centre of the corner cube (the one learnable from the start)
    in the relevant dimensions, half a cube's width as std; irrelevant dimensions uniform."""
    mean, std = _uniform_gaussian(env)
    half = 0.5 / env.cubes_per_dim
    mean[: env.dims], std[: env.dims] = [half] * env.dims, [half] * env.dims
    return mean, std


def _start(env: HypercubeEnv, mean_key: str, std_key: str) -> dict[str, Any]:
    """The corner cube as a teacher's start Gaussian, under that teacher's option names."""
    mean, std = _corner(env)
    return {mean_key: mean, std_key: std}


def _target(env: HypercubeEnv) -> dict[str, Any]:
    mean, std = _uniform_gaussian(env)
    return {"perf_lb": _mastery(env), "target_mean": mean, "target_std": std}


#: What a teacher is given on the toy unless the run's options say otherwise (docs/toy.md):
#:
#: - every threshold a teacher compares rewards with is the toy's mastery level (a reward above it
#:   means the cube is mastered);
#: - a teacher that moves towards a target distribution (SPDL, CURROT) gets the Gaussian with the
#:   moments of the uniform distribution the toy scores;
#: - a teacher whose algorithm starts from given easy tasks (ADR's start task, GoalGAN's
#:   pretraining Gaussian, SPDL's initial Gaussian) starts at the corner cube, the one learnable
#:   from the start.
#:
#: Teachers absent here (random, ALP-GMM, RIAC, Covar-GMM) run at their defaults.
TOY_PROFILE: dict[str, Callable[[HypercubeEnv], dict[str, Any]]] = {
    "spalp": lambda env: {"reward_range": TOY_REWARD_RANGE},
    "adr": lambda env: {"max_reward_thr": _mastery(env), "min_reward_thr": 0.0,
                        "init_task": _corner(env)[0]},
    "goal-gan": lambda env: {"success_threshold": _mastery(env), "use_pretrained_samples": True,
                             **_start(env, "initial_mean", "initial_std")},
    "setter-solver": lambda env: {"success_threshold": _mastery(env)},
    "spdl": lambda env: {**_target(env), **_start(env, "init_mean", "init_std")},
    "currot": _target,
}  # fmt: skip


def toy_options(name: str, env: HypercubeEnv, options: dict[str, Any] | None = None) -> dict:
    """The options teacher ``name`` runs with on ``env``: :data:`TOY_PROFILE`'s, then
    ``options`` (a run's own) over them."""
    profile = TOY_PROFILE.get(name)
    return {**(profile(env) if profile is not None else {}), **(options or {})}


def make_toy_teacher(spec: RunSpec, env: HypercubeEnv) -> Teacher:
    """The teacher of a toy run, seeded with the run's seed (:func:`toy_options`)."""
    options = toy_options(spec.teacher["name"], env, spec.teacher.get("options", {}))
    return make(spec.teacher["name"], env.task_space, seed=spec.seed, **options)


@register_run_kind("toy")
def run_toy(spec: RunSpec, run_dir: Path, *, progress: bool = False) -> dict[str, Any]:
    """Run ``spec.episodes`` episodes; write curve, fit log, mixtures and the teacher state."""
    env = HypercubeEnv(**{"seed": spec.seed, **spec.env})
    teacher = make_toy_teacher(spec, env)
    fit_log = FitLog(run_dir, teacher.task_space)  # empty for a teacher that never fits
    teacher.add_fit_listener(fit_log)
    curve = _play(spec, env, teacher, progress)
    write_csv(run_dir / CURVE, ["episode", "mastered"], curve)
    fit_log.flush()
    teacher.save(run_dir / TEACHER_STATE)
    return {**_metrics(env, fit_log), **_teacher_metrics(teacher)}


def _teacher_metrics(teacher: Teacher) -> dict[str, float]:
    """The final teacher's finite :meth:`~spalp.teachers.Teacher.metrics` as ``teacher_<name>``
    (descriptive: ADR's box, SPDL's KL to the target, GoalGAN's trainings, ...)."""
    numbers = {k: v for k, v in teacher.metrics().items()
               if not isinstance(v, bool) and isinstance(v, int | float)}  # fmt: skip
    return {f"teacher_{k}": float(v) for k, v in numbers.items() if np.isfinite(v)}


def _play(spec: RunSpec, env: HypercubeEnv, teacher: Teacher, progress: bool) -> list[tuple]:
    """The episodes of the run; returns the curve rows ``(episode, % mastered)``."""
    curve: list[tuple[int, float]] = [(0, env.score())]
    desc = spec.labels.get("teacher", spec.teacher["name"])
    bar = progress_bar(spec.episodes, progress, desc=desc, unit="ep", leave=False, mininterval=0.5)
    for episode in range(1, spec.episodes + 1):
        task = teacher.sample()
        teacher.update(task, env.episode(task))
        if episode % CURVE_EVERY == 0 or episode == spec.episodes:
            curve.append((episode, env.score()))
            if bar is not None:
                bar.update(episode - bar.n)
                bar.set_postfix(mastered=f"{curve[-1][1]:.1f}%")
    if bar is not None:
        bar.close()
    return curve


def _metrics(env: HypercubeEnv, fit_log: FitLog) -> dict[str, Any]:
    rows = fit_log.rows
    out: dict[str, Any] = {"final_mastered": float(env.score()), "n_fits": len(rows)}
    if rows:
        out["mean_k"] = float(np.mean([f["k"] for f in rows]))
        if "regularized" in rows[0]:
            out["regularized_share"] = float(np.mean([f["regularized"] for f in rows]))
    return out
