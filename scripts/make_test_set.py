"""Generate (or check) the fixed test sets stored in ``spalp/data``.

    python scripts/make_test_set.py          # (re)write all test set files
    python scripts/make_test_set.py --check  # exit 1 if a stored file differs from a fresh draw
    python scripts/make_test_set.py --only stump-tracks   # one profile's files

- ``stump_tracks_original_test_set.json``: the original code's 50 Stump Tracks test tasks
  (legacy ``numpy.random.seed(4222)``, per task ``uniform(0, 3)`` height then ``uniform(0, 6)``
  spacing: ``spalp.rl.test_sets.draw_original_stump_tracks``), the default test set;
- ``stump_tracks_test_set.json``: 50 tasks drawn uniformly over the Stump Tracks task space
  ([0, 3] x [0, 6]) with ``spalp.rl.evaluation.draw_test_set(space, 50, STUMP_TRACKS_SEED)``:
  height first, then spacing (``[evaluation] test_set = "spalp"``).
- ``ball_catching_target_test_set.json``: 200 contexts ``(phi, r, d)`` from the target
  distribution mu(c), ``sample_target_context(numpy.random.default_rng(BALL_CATCHING_TARGET_SEED),
  200)`` (clipped Gaussian; needs MuJoCo, as it imports ``spalp.envs.ball_catching``).
- ``ball_catching_uniform_test_set.json``: 200 contexts uniform over the context box,
  ``draw_test_set(TASK_SPACE, 200, BALL_CATCHING_UNIFORM_SEED)`` (the SPALP paper's "random tasks").
- ``point_mass_target_test_set.json``: 50 point-mass contexts (gate position, width, friction)
  from the target distribution mu(c), ``sample_target_context(numpy.random.default_rng(
  POINT_MASS_TARGET_SEED), 50)`` (clipped Gaussian; SPDL's evaluation draws 50 contexts from mu).
- ``point_mass_uniform_test_set.json``: 50 contexts uniform over the context box,
  ``draw_test_set(TASK_SPACE, 50, POINT_MASS_UNIFORM_SEED)``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from spalp.rl.profiles import get_profile
from spalp.rl.test_sets import (
    BALL_CATCHING_TARGET_SEED,
    BALL_CATCHING_UNIFORM_SEED,
    POINT_MASS_TARGET_SEED,
    POINT_MASS_UNIFORM_SEED,
    STUMP_TRACKS_ORIGINAL_SEED,
    STUMP_TRACKS_SEED,
    draw_original_stump_tracks,
    draw_test_set,
)
from spalp.tasks import TaskSpace

DATA = Path(__file__).resolve().parents[1] / "src" / "spalp" / "data"


def _document(name: str, description: str, seed: int, space: TaskSpace, tasks: np.ndarray) -> str:
    """The JSON text of one test set file (one task per line)."""
    doc = {
        "name": name,
        "description": description,
        "generated_by": "scripts/make_test_set.py",
        "seed": seed,
        "task_space": space.to_dict(),
    }
    head = json.dumps(doc, indent=1)[:-2]  # without the closing brace
    rows = ",\n".join("  " + json.dumps([float(x) for x in task]) for task in tasks)
    return f'{head},\n "tasks": [\n{rows}\n ]\n}}\n'


def stump_tracks() -> dict[str, str]:
    """``{file name: JSON text}`` of the walker's test set."""
    n = 50
    space = get_profile("stump-tracks").task_space
    tasks = draw_test_set(space, n, STUMP_TRACKS_SEED)
    text = _document(
        "stump-tracks",
        f"{n} Stump Tracks test tasks drawn uniformly over the task space with "
        "numpy.random.default_rng(seed).random((n, 2)) mapped to the box; each task is "
        "[stump_height, obstacle_spacing] (height first, then spacing)",
        STUMP_TRACKS_SEED,
        space,
        tasks,
    )
    original = _document(
        "stump-tracks-original",
        f"the original ALP-GMM code's {n} Stump Tracks test tasks: numpy.random.seed(seed), then "
        "per task stump_height = numpy.random.uniform(0, 3) and obstacle_spacing = "
        "numpy.random.uniform(0, 6); each task is [stump_height, obstacle_spacing]",
        STUMP_TRACKS_ORIGINAL_SEED,
        space,
        draw_original_stump_tracks(n),
    )
    return {"stump_tracks_test_set.json": text, "stump_tracks_original_test_set.json": original}


def ball_catching() -> dict[str, str]:
    """``{file name: JSON text}`` of the two ball-catching test sets."""
    from spalp.envs.ball_catching import TASK_SPACE, sample_target_context

    n = 200
    target = sample_target_context(np.random.default_rng(BALL_CATCHING_TARGET_SEED), n)
    uniform = draw_test_set(TASK_SPACE, n, BALL_CATCHING_UNIFORM_SEED)
    return {
        "ball_catching_target_test_set.json": _document(
            "ball-catching-target",
            f"{n} ball-catching contexts [phi, r, d] from the target distribution mu(c): "
            "spalp.envs.ball_catching.sample_target_context(numpy.random.default_rng(seed), n) "
            "(independent Gaussians, mean (0.3375 pi, 0.85, 2.375), variances (0.2 pi, 0.15, 1.0), "
            "clipped to the bounds)",
            BALL_CATCHING_TARGET_SEED,
            TASK_SPACE,
            target,
        ),
        "ball_catching_uniform_test_set.json": _document(
            "ball-catching-uniform",
            f"{n} ball-catching contexts [phi, r, d] drawn uniformly over the context box with "
            "numpy.random.default_rng(seed).random((n, 3)) mapped to the box (the SPALP paper's "
            "random tasks)",
            BALL_CATCHING_UNIFORM_SEED,
            TASK_SPACE,
            uniform,
        ),
    }


def point_mass() -> dict[str, str]:
    """``{file name: JSON text}`` of the two point-mass test sets."""
    from spalp.envs.point_mass import TASK_SPACE, sample_target_context

    n = 50
    target = sample_target_context(np.random.default_rng(POINT_MASS_TARGET_SEED), n)
    uniform = draw_test_set(TASK_SPACE, n, POINT_MASS_UNIFORM_SEED)
    return {
        "point_mass_target_test_set.json": _document(
            "point-mass-target",
            f"{n} point-mass contexts [gate_position, gate_width, friction] from the target "
            "distribution mu(c): spalp.envs.point_mass.sample_target_context("
            "numpy.random.default_rng(seed), n) (independent Gaussians, mean (2.5, 0.5, 0), "
            "standard deviations (4e-3, 3.75e-3, 2e-3), clipped to the bounds)",
            POINT_MASS_TARGET_SEED,
            TASK_SPACE,
            target,
        ),
        "point_mass_uniform_test_set.json": _document(
            "point-mass-uniform",
            f"{n} point-mass contexts [gate_position, gate_width, friction] drawn uniformly over "
            "the context box with numpy.random.default_rng(seed).random((n, 3)) mapped to the box",
            POINT_MASS_UNIFORM_SEED,
            TASK_SPACE,
            uniform,
        ),
    }


BUILDERS: dict[str, Callable[[], dict[str, str]]] = {
    "stump-tracks": stump_tracks,
    "ball-catching": ball_catching,
    "point-mass": point_mass,
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="verify the stored files only")
    parser.add_argument("--only", choices=sorted(BUILDERS), help="one profile's test sets")
    args = parser.parse_args()
    names = [args.only] if args.only else list(BUILDERS)
    status = 0
    for profile in names:
        for file_name, text in BUILDERS[profile]().items():
            out = DATA / file_name
            if args.check:
                same = out.is_file() and out.read_text(encoding="utf-8") == text
                print(f"{out}: {'up to date' if same else 'DIFFERS from a fresh draw'}")
                status = status if same else 1
            else:
                out.write_text(text, encoding="utf-8")
                print(f"wrote {out}")
    return status


if __name__ == "__main__":
    sys.exit(main())
