"""Checkpoints of ``jax-ppo`` runs: the student's arrays, the teacher, the tasks in flight.

A checkpoint at env step ``s`` is, in ``RUN_DIR/checkpoints/``:

- ``student_<s>.npz``: every leaf of the student's state (parameters, Adam state, the envs
  mid-episode, the running returns, the PRNG key), named ``leaf_0000`` ... in
  ``jax.tree_util`` order, plus ``in_flight_tickets`` / ``in_flight_tasks`` (the episodes
  started and not yet fed to the teacher: their tickets and float64 tasks);
- ``teacher_<s>.npz``: the teacher (:meth:`spalp.teachers.Teacher.save`, no pickles);
- ``state_<s>.json``: ``{"algo": "jax-ppo", "step", "iteration", "started",
  "teacher_episodes", "student", "teacher"}`` (``started``: episodes started so far);
- ``latest.json``: ``{"state": "state_<s>.json", "step": s}``, written last.

The two newest checkpoints are kept: a batch of runs checkpoints its runs one after the other,
and a batch killed in between resumes from the newest step that all its runs have
(:func:`complete_steps`). Every file is read and checked against the state a fresh run would
have (tree structure, shapes, dtypes) before anything is used: a damaged or foreign file is a
``ValueError`` naming it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import jax
import numpy as np

from spalp.records import LATEST, checkpoint_file, checkpoint_steps, read_json, write_json
from spalp.records.files import write_npz
from spalp.teachers import Teacher

__all__ = ["KEEP", "complete_steps", "read_checkpoint", "write_checkpoint"]

#: Checkpoints kept per run.
KEEP = 2
ALGO = "jax-ppo"


def write_checkpoint(
    ckpt_dir: Path,
    *,
    step: int,
    iteration: int,
    student: Any,
    teacher: Teacher,
    in_flight: dict[int, np.ndarray],
    started: int,
) -> None:
    """Write the checkpoint at ``step`` (``student``: one run's pytree, host arrays) and drop
    all but the :data:`KEEP` newest ones."""
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    leaves = jax.tree_util.tree_leaves(student)
    arrays = {f"leaf_{i:04d}": np.asarray(leaf) for i, leaf in enumerate(leaves)}
    tickets = np.array(sorted(in_flight), dtype=np.int64)
    tasks = [in_flight[int(t)] for t in tickets]
    arrays["in_flight_tickets"] = tickets
    arrays["in_flight_tasks"] = (
        np.array(tasks, np.float64).reshape(len(tickets), -1) if tasks else np.zeros((0, 0))
    )
    names = {kind: checkpoint_file(kind, step) for kind in ("student", "teacher", "state")}
    write_npz(ckpt_dir / names["student"], arrays)
    teacher.save(ckpt_dir / names["teacher"])
    write_json(ckpt_dir / names["state"], {
        "algo": ALGO, "step": int(step), "iteration": int(iteration), "started": int(started),
        "teacher_episodes": int(teacher.n_episodes_), "student": names["student"],
        "teacher": names["teacher"],
    })  # fmt: skip
    write_json(ckpt_dir / LATEST, {"state": names["state"], "step": int(step)})
    for old in complete_steps(ckpt_dir)[:-KEEP]:
        for kind in ("state", "student", "teacher"):
            (ckpt_dir / checkpoint_file(kind, old)).unlink(missing_ok=True)


def complete_steps(ckpt_dir: str | os.PathLike[str]) -> list[int]:
    """Steps of the checkpoints in ``ckpt_dir`` whose three files exist, oldest first."""
    d = Path(ckpt_dir)
    return [
        step
        for step, _ in checkpoint_steps(d, "state")
        if all((d / checkpoint_file(k, step)).is_file() for k in ("student", "teacher"))
    ]


def read_checkpoint(ckpt_dir: Path, step: int, template: Any) -> dict[str, Any]:
    """The checkpoint at ``step``, checked: ``{"state", "student", "in_flight", "teacher_file"}``.

    ``template``: a fresh run's student pytree (host arrays); the stored leaves must have its
    structure, shapes and dtypes. The teacher is not loaded here (the caller checks it against the
    run, :func:`spalp.rl.teachers.start_teacher`); ``teacher_file`` is its path.
    """
    state_path = ckpt_dir / checkpoint_file("state", step)
    state = read_json(state_path)
    where = f"checkpoint file {state_path}"
    if not isinstance(state, dict) or state.get("algo") != ALGO:
        raise ValueError(f"{where} is not a {ALGO} checkpoint state; the checkpoint is damaged")
    for key in ("step", "iteration", "started", "teacher_episodes"):
        value = state.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"{where}: {key} must be an integer >= 0, got {value!r}")
    if state["step"] != step:
        raise ValueError(f"{where} says step {state['step']}; the checkpoint is damaged")
    student_path = ckpt_dir / checkpoint_file("student", step)
    arrays = _read_npz(student_path)
    leaves, treedef = jax.tree_util.tree_flatten(template)
    restored = [_leaf(arrays, i, leaf, student_path) for i, leaf in enumerate(leaves)]
    tickets = _array(arrays, "in_flight_tickets", student_path, np.int64, 1)
    tasks = _array(arrays, "in_flight_tasks", student_path, np.float64, 2)
    if len(tickets) != len(tasks) or len(set(tickets.tolist())) != len(tickets):
        raise ValueError(f"checkpoint file {student_path}: the tasks in flight do not match")
    extra = set(arrays) - {f"leaf_{i:04d}" for i in range(len(leaves))}
    extra -= {"in_flight_tickets", "in_flight_tasks"}
    if extra:
        raise ValueError(f"checkpoint file {student_path} holds unknown arrays {sorted(extra)}")
    return {
        "state": state,
        "student": jax.tree_util.tree_unflatten(treedef, restored),
        "in_flight": {int(t): task for t, task in zip(tickets, tasks, strict=True)},
        "teacher_file": ckpt_dir / checkpoint_file("teacher", step),
    }


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as archive:
            return {name: archive[name] for name in archive.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"checkpoint file {path} is not a readable .npz archive ({exc})") from None


def _leaf(arrays: dict[str, np.ndarray], i: int, like: Any, path: Path) -> np.ndarray:
    like = np.asarray(like)
    return _array(arrays, f"leaf_{i:04d}", path, like.dtype, like.ndim, like.shape)


def _array(
    arrays: dict[str, np.ndarray],
    name: str,
    path: Path,
    dtype: Any,
    ndim: int,
    shape: tuple[int, ...] | None = None,
) -> np.ndarray:
    if name not in arrays:
        raise ValueError(f"checkpoint file {path} has no array {name!r}; the checkpoint is damaged")
    value = arrays[name]
    if value.dtype != np.dtype(dtype) or value.ndim != ndim or (shape and value.shape != shape):
        raise ValueError(
            f"checkpoint file {path}: array {name!r} is {value.dtype} {value.shape}, expected "
            f"{np.dtype(dtype)} with {ndim} dimension(s){f' {shape}' if shape else ''}"
        )
    if value.dtype.kind == "f" and not np.all(np.isfinite(value)):
        raise ValueError(f"checkpoint file {path}: array {name!r} holds non-finite values")
    return value
