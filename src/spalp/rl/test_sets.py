"""The fixed test sets: drawing them, reading them from ``spalp/data``, taking their first tasks.

Stump Tracks has two sets of 50 tasks over ``[0, 3] x [0, 6]`` (rows ``[stump_height,
obstacle_spacing]``), chosen with ``[evaluation] test_set``:

- ``"original"`` (the default), ``stump_tracks_original_test_set.json``: the 50 tasks of the
  ALP-GMM paper's code, on which its "% of test tracks mastered" is measured. Its generator seeds
  NumPy's legacy global generator with :data:`STUMP_TRACKS_ORIGINAL_SEED` (4222) and draws, task
  by task, the height ``uniform(0, 3)`` and then the spacing ``uniform(0, 6)``
  (:func:`draw_original_stump_tracks`; ``numpy.random.RandomState(4222)`` gives the same stream);
- ``"spalp"``, ``stump_tracks_test_set.json``: our own earlier draw,
  ``numpy.random.default_rng(STUMP_TRACKS_SEED).random((50, 2))`` mapped to the box
  (:func:`draw_test_set`).

``scripts/make_test_set.py`` regenerates every file (``--check`` verifies them).

Ball catching has two sets of 200 contexts each:

- ``ball_catching_target_test_set.json``: drawn from the target distribution mu(c) by
  ``spalp.envs.ball_catching.sample_target_context(numpy.random.default_rng(seed), 200)`` with
  seed :data:`BALL_CATCHING_TARGET_SEED` (clipped Gaussian, rows ``(phi, r, d)``);
- ``ball_catching_uniform_test_set.json``: uniform over the context box (the SPALP paper's
  "random tasks"), ``draw_test_set(TASK_SPACE, 200, BALL_CATCHING_UNIFORM_SEED)``.

The point mass has two sets of 50 contexts each (gate position, gate width, friction):

- ``point_mass_target_test_set.json``: drawn from the target distribution mu(c) (a narrow gate
  at x = 2.5) by ``spalp.envs.point_mass.sample_target_context(numpy.random.default_rng(seed),
  50)`` with seed :data:`POINT_MASS_TARGET_SEED` (SPDL's evaluation: 50 contexts from mu);
- ``point_mass_uniform_test_set.json``: uniform over the context box,
  ``draw_test_set(TASK_SPACE, 50, POINT_MASS_UNIFORM_SEED)``.
"""

from __future__ import annotations

import json
import os
from importlib import resources
from typing import Any

import numpy as np

from spalp.tasks import TaskSpace

__all__ = [
    "BALL_CATCHING_TARGET_SEED",
    "BALL_CATCHING_UNIFORM_SEED",
    "POINT_MASS_TARGET_SEED",
    "POINT_MASS_UNIFORM_SEED",
    "STUMP_TRACKS_ORIGINAL_SEED",
    "STUMP_TRACKS_SEED",
    "draw_original_stump_tracks",
    "draw_test_set",
    "first_tasks",
    "load_test_set",
    "read_test_set_file",
]

#: Seed of our own Stump Tracks test set (``"spalp"``).
STUMP_TRACKS_SEED = 20_190_000
#: Seed of the original code's Stump Tracks test set (``"original"``, NumPy's legacy generator).
STUMP_TRACKS_ORIGINAL_SEED = 4222
#: Seeds of the ball-catching test sets (200 contexts from mu(c); 200 uniform contexts).
BALL_CATCHING_TARGET_SEED = 20_200_001
BALL_CATCHING_UNIFORM_SEED = 20_200_002
#: Seeds of the point-mass test sets (50 contexts from mu(c); 50 uniform contexts).
POINT_MASS_TARGET_SEED = 20_200_101
POINT_MASS_UNIFORM_SEED = 20_200_102


def draw_test_set(space: TaskSpace, n: int, seed: int) -> np.ndarray:
    """``n`` tasks drawn uniformly in ``space``: float64 ``(n, d)``, columns in space order."""
    return space.sample_uniform(np.random.default_rng(seed), size=n)


def draw_original_stump_tracks(n: int = 50) -> np.ndarray:
    """The original code's Stump Tracks test tasks: float64 ``(n, 2)``, rows ``[height, spacing]``.

    A legacy ``RandomState(4222)`` draws, task by task, ``uniform(0, 3)`` then ``uniform(0, 6)``,
    the stream the original's ``np.random.seed(4222)`` + ``np.random.uniform`` calls produce.
    """
    rng = np.random.RandomState(STUMP_TRACKS_ORIGINAL_SEED)
    return np.array([[rng.uniform(0, 3), rng.uniform(0, 6)] for _ in range(n)], dtype=np.float64)


def load_test_set(name: str) -> tuple[np.ndarray, dict[str, Any]]:
    """Read a test set file of ``spalp/data`` (e.g. ``"stump_tracks_test_set.json"``).

    Returns the tasks (float64 ``(n, d)``, task units) and the file's metadata (seed, task space).
    """
    try:
        text = resources.files("spalp").joinpath("data", name).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"no test set {name!r} in spalp/data") from None
    data = json.loads(text)
    tasks = np.asarray(data["tasks"], dtype=np.float64)
    space = TaskSpace.from_dict(data["task_space"])
    for i, task in enumerate(tasks):
        space.check(task, what=f"test task {i} of {name}")
    return tasks, data


def first_tasks(name: str, n: int | None, profile_name: str) -> np.ndarray:
    """The first ``n`` tasks (all for ``None``) of test set file ``name``: float64 ``(n, d)``.

    ``ValueError`` when the set holds fewer than ``n`` tasks (``profile_name`` is for the message).
    """
    tasks, _ = load_test_set(name)
    if n is None:
        return tasks
    if n > len(tasks):
        raise ValueError(
            f"[evaluation] n_tasks = {n} but the {profile_name} test set {name} has "
            f"{len(tasks)} tasks"
        )
    return tasks[:n]


def read_test_set_file(
    path: str | os.PathLike[str], space: TaskSpace, *, where: str = "--test-set"
) -> np.ndarray:
    """The tasks of one's own test-set JSON file: float64 ``(n, d)``, each checked in ``space``.

    The file holds ``{"tasks": [[...], ...]}`` in ``space``'s order and units, with optionally
    its ``"task_space"`` (``TaskSpace.to_dict()``, then it must be ``space``), as the files of
    ``spalp/data`` do; a run's ``test_set.json`` (``{"names": ..., "sets": {"test": ...}}``) is
    read too. ``ValueError`` naming ``where`` and the file for anything else.
    """
    shown = f"{where} {os.fspath(path)}"
    try:
        with open(path, encoding="utf-8") as f:
            data = json.loads(f.read())
    except OSError as exc:
        raise ValueError(f"{shown}: cannot read it ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{shown} is not a JSON text file ({exc})") from None
    if isinstance(data, dict) and "tasks" not in data and isinstance(data.get("sets"), dict):
        if list(data.get("names", space.names)) != list(space.names):
            raise ValueError(
                f"{shown} holds tasks over {data.get('names')}, the run's are {list(space.names)}"
            )
        data = {"tasks": data["sets"].get("test")}
    if not isinstance(data, dict) or not isinstance(data.get("tasks"), list) or not data["tasks"]:
        raise ValueError(f"{shown} must hold a JSON object with a non-empty 'tasks' list")
    if data.get("task_space") is not None:
        try:
            declared = TaskSpace.from_dict(data["task_space"])
        except (ValueError, TypeError, KeyError) as exc:
            raise ValueError(f"{shown}: its task_space is not one ({exc})") from None
        if declared != space:
            raise ValueError(f"{shown} declares {declared!r}; the run's task space is {space!r}")
    rows = data["tasks"]
    for i, task in enumerate(rows):
        if not isinstance(task, list) or len(task) != space.dim:
            raise ValueError(
                f"{shown}: task {i} must be a list of {space.dim} numbers "
                f"({', '.join(space.names)}), got {task!r}"
            )
        if any(isinstance(v, bool) or not isinstance(v, int | float) for v in task):
            raise ValueError(f"{shown}: task {i} must hold numbers, got {task!r}")
        space.check(task, what=f"{shown}: task {i}")
    return np.asarray(rows, dtype=np.float64)
