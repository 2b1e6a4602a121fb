"""Inspect and plot a saved teacher: its settings, metrics, mixture and history, and a figure.

A teacher's state is one ``.npz`` file (``Teacher.save``; ``spalp train`` writes one per
checkpoint, ``RUN_DIR/checkpoints/teacher_<step>.npz``). ``Teacher.load`` rebuilds it exactly,
so it can be inspected, sampled from, or trained on. Without a file this script first makes
one: an ALP-GMM teacher that learns the toy hypercube (``spalp.envs.HypercubeEnv``, numpy only)
for 20 000 episodes (2 000 with ``--smoke``) and saves itself.

    python examples/inspect_teacher.py                          # make a teacher, then inspect it
    python examples/inspect_teacher.py runs/cartpole/checkpoints/teacher_10000.npz
    python examples/inspect_teacher.py --smoke                  # a few seconds

Writes ``teacher.png`` (``--out``): the episodes of the teacher's history over the first two task
dimensions, coloured by their absolute learning progress, the mixture's components as ellipses
(two standard deviations) and 300 tasks the teacher would sample next. For the figures of a whole
run directory (curves, mixtures over time) use ``spalp plot RUN_DIR``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from spalp.envs import HypercubeEnv
from spalp.teachers import Teacher, make


def make_saved_teacher(path: Path, episodes: int) -> Path:
    """Train ALP-GMM on the 2-D toy hypercube for ``episodes`` episodes and save it."""
    env = HypercubeEnv(dims=2, cubes_per_dim=10, growth="sigmoid", transfer=True)
    teacher = make("alp-gmm", env.task_space, reward_range=(0.0, 1.0), seed=0)
    for _ in range(episodes):
        task = teacher.sample()
        teacher.update(task, env.episode(task))
    print(f"toy hypercube: {env.score():.0f}% of the cubes mastered after {episodes} episodes")
    return teacher.save(path)


def to_task_units(teacher: Teacher, work: np.ndarray) -> np.ndarray:
    """The teacher's working coordinates (the unit cube with ``normalize_tasks``, the default;
    else task units) of ``work`` ``(n, d)`` in task units."""
    if not getattr(teacher, "normalize_tasks", True):
        return work
    space = teacher.task_space
    return space.low + work * (space.high - space.low)


def describe(teacher: Teacher) -> None:
    state = teacher.state_dict()["meta"]
    print(f"teacher: {teacher.name} over {teacher.task_space}")
    print(f"episodes seen: {teacher.n_episodes_}; state format {state.get('format_version')}")
    for name, value in teacher.metrics().items():
        print(f"  {name:>14} = {value:.4g}")
    gmm = getattr(teacher, "gmm_", None)
    if gmm is None:
        print("no mixture fitted yet (still in its random bootstrap)")
        return
    space = teacher.task_space
    centres = to_task_units(teacher, gmm.means[:, :-1])
    print(f"mixture: {len(gmm.weights)} components ({gmm.criterion}); by mean ALP:")
    for k in np.argsort(-gmm.means[:, -1]):
        centre = centres[k]
        where = ", ".join(f"{n}={v:.2f}" for n, v in zip(space.names, centre, strict=True))
        print(f"  weight {gmm.weights[k]:.2f}  ALP {gmm.means[k, -1]:.3f}  at {where}")


def plot(teacher: Teacher, out_png: Path) -> Path:
    """The history coloured by ALP, the mixture and the next tasks over the first two task
    dimensions (one dimension: the task against the episode's reward)."""
    space = teacher.task_space
    flat = space.dim == 1
    fig, ax = plt.subplots(figsize=(6, 5))
    history = getattr(teacher, "history_", None)  # ALP-GMM and SPALP keep their episodes
    if history is not None and history.n:
        tasks = to_task_units(teacher, history.tasks)
        y = history.rewards if flat else tasks[:, 1]
        alp = np.abs(history.rewards - history.nn_rewards)
        dots = ax.scatter(tasks[:, 0], y, c=alp, s=4, cmap="viridis")
        fig.colorbar(dots, ax=ax, label="absolute learning progress")
    gmm = getattr(teacher, "gmm_", None)
    if gmm is not None and not flat:
        angles = np.linspace(0, 2 * np.pi, 100)
        circle = np.stack([np.cos(angles), np.sin(angles)])
        for mean, cov in zip(gmm.means, gmm.covariances, strict=True):
            vals, vecs = np.linalg.eigh(cov[:2, :2])
            ring = mean[:2, None] + vecs @ (2 * np.sqrt(np.maximum(vals, 0))[:, None] * circle)
            full = np.zeros((ring.shape[1], space.dim))  # dimensions past 2 do not matter here
            full[:, :2] = ring.T
            ring = to_task_units(teacher, full)[:, :2].T
            ax.plot(ring[0], ring[1], color="crimson", lw=1)
    upcoming = teacher.sample_batch(300)  # advances this loaded copy only, not the file
    y = np.zeros(len(upcoming)) if flat else upcoming[:, 1]
    ax.scatter(upcoming[:, 0], y, marker="x", s=10, color="black", label="next 300 tasks")
    ax.set(xlabel=space.names[0], xlim=(space.low[0], space.high[0]),
           title=f"{teacher.name} after {teacher.n_episodes_} episodes")  # fmt: skip
    if flat:
        ax.set(ylabel="teacher reward of the episode")
    else:
        ax.set(ylabel=space.names[1], ylim=(space.low[1], space.high[1]))
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
    return out_png


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("teacher_file", nargs="?", help="a teacher .npz (default: make one)")
    parser.add_argument("--out", default=".", help="folder of teacher.png (default: here)")
    parser.add_argument("--smoke", action="store_true", help="a small teacher: seconds")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = args.teacher_file or make_saved_teacher(out / "teacher.npz",
                                                   2_000 if args.smoke else 20_000)  # fmt: skip
    teacher = Teacher.load(path)  # any registered teacher; refuses damaged files
    describe(teacher)
    print(f"wrote {plot(teacher, out / 'teacher.png')}")
