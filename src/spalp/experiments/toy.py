"""Toy-hypercube runs: a teacher picks tasks, the simulated student is :class:`HypercubeEnv`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from spalp._progress import progress_bar
from spalp.envs.hypercube import HypercubeEnv
from spalp.experiments.runs import RunSpec, register_run_kind
from spalp.records import CURVE, TEACHER_STATE, FitLog, write_csv
from spalp.teachers import Teacher, make

__all__ = ["CURVE_EVERY", "make_toy_teacher", "run_toy"]

#: Episodes between two points of the % mastered curve.
CURVE_EVERY = 1000
#: The toy returns rewards in [0, 1]; SPALP normalises from this range (the identity here).
TOY_REWARD_RANGE = (0.0, 1.0)


def make_toy_teacher(spec: RunSpec, env: HypercubeEnv) -> Teacher:
    """The teacher of a toy run, seeded with the run's seed."""
    options = dict(spec.teacher.get("options", {}))
    if spec.teacher["name"] == "spalp":
        options.setdefault("reward_range", TOY_REWARD_RANGE)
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
    return _metrics(env, fit_log)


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
