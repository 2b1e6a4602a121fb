"""Toy-hypercube runs: a teacher picks tasks, the simulated student is :class:`HypercubeEnv`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from spalp._progress import progress_bar
from spalp.envs.hypercube import HypercubeEnv
from spalp.experiments.io import write_csv, write_npz
from spalp.experiments.runs import RunSpec, register_run_kind
from spalp.teachers import make

__all__ = ["CURVE_EVERY", "make_toy_teacher", "run_toy"]

#: Episodes between two points of the % mastered curve.
CURVE_EVERY = 1000
#: The toy returns rewards in [0, 1]; SPALP normalises from this range (the identity here).
TOY_REWARD_RANGE = (0.0, 1.0)


def make_toy_teacher(spec: RunSpec, env: HypercubeEnv):
    """The teacher of a toy run, seeded with the run's seed."""
    options = dict(spec.teacher.get("options", {}))
    if spec.teacher["name"] == "spalp":
        options.setdefault("reward_range", TOY_REWARD_RANGE)
    return make(spec.teacher["name"], env.task_space, seed=spec.seed, **options)


@register_run_kind("toy")
def run_toy(spec: RunSpec, run_dir: Path, *, progress: bool = False) -> dict[str, Any]:
    """Run ``spec.episodes`` episodes; write curve, fits, mixtures and the teacher state."""
    env = HypercubeEnv(**{"seed": spec.seed, **spec.env})
    teacher = make_toy_teacher(spec, env)
    fits = getattr(teacher, "fits_", None)
    snapshots: dict[str, np.ndarray] = {}
    fit_episodes: list[int] = []
    curve: list[tuple[int, float]] = [(0, env.score())]
    desc = spec.labels.get("teacher", spec.teacher["name"])
    bar = progress_bar(spec.episodes, progress, desc=desc, unit="ep", leave=False, mininterval=0.5)
    n_fits = 0
    for episode in range(1, spec.episodes + 1):
        task = teacher.sample()
        teacher.update(task, env.episode(task))
        if fits is not None and len(fits) != n_fits:
            n_fits = len(fits)
            _snapshot(teacher, snapshots, len(fit_episodes))
            fit_episodes.append(episode)
        if episode % CURVE_EVERY == 0 or episode == spec.episodes:
            curve.append((episode, env.score()))
            if bar is not None:
                bar.update(episode - bar.n)
                bar.set_postfix(mastered=f"{curve[-1][1]:.1f}%")
    if bar is not None:
        bar.close()

    write_csv(run_dir / "curve.csv", ["episode", "mastered"], curve)
    if fits is not None:
        keys = list(fits[0]) if fits else ["episode", "k", "mean_alp", "criterion"]
        write_csv(run_dir / "fits.csv", keys, [[rec[k] for k in keys] for rec in fits])
        snapshots["fit_episodes"] = np.asarray(fit_episodes, dtype=np.int64)
        snapshots["task_low"] = env.task_space.low
        snapshots["task_high"] = env.task_space.high
        write_npz(run_dir / "mixtures.npz", snapshots)
    teacher.save(run_dir / "teacher_state.npz")
    out: dict[str, Any] = {"final_mastered": float(env.score()), "n_fits": n_fits}
    if fits:
        out["mean_k"] = float(np.mean([f["k"] for f in fits]))
        if "regularized" in fits[0]:
            out["regularized_share"] = float(np.mean([f["regularized"] for f in fits]))
    return out


def _snapshot(teacher: Any, snapshots: dict[str, np.ndarray], i: int) -> None:
    gmm = teacher.gmm_
    if gmm is not None:
        snapshots[f"fit{i}_weights"] = gmm.weights
        snapshots[f"fit{i}_means"] = gmm.means
        snapshots[f"fit{i}_covariances"] = gmm.covariances
    hist = teacher.history_
    w = slice(max(0, hist.n - teacher.fit_rate), hist.n)
    X = np.column_stack([hist.tasks[w], teacher.window_alps()])
    snapshots[f"fit{i}_X"] = X.astype(np.float32)
