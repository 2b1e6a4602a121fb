"""Generate (or check) the fixed Stump Tracks test set stored in ``spalp/data``.

    python scripts/make_test_set.py          # (re)write src/spalp/data/stump_tracks_test_set.json
    python scripts/make_test_set.py --check  # exit 1 if the stored file differs from a fresh draw

50 tasks drawn uniformly over the Stump Tracks task space ([0, 3] x [0, 6]) with
``spalp.rl.evaluation.draw_test_set(space, 50, STUMP_TRACKS_SEED)``: height first, then spacing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from spalp.rl.evaluation import STUMP_TRACKS_SEED, draw_test_set
from spalp.rl.profiles import get_profile

OUT = Path(__file__).resolve().parents[1] / "src" / "spalp" / "data" / "stump_tracks_test_set.json"
N_TASKS = 50


def build() -> str:
    """The JSON text of the test set file."""
    space = get_profile("stump-tracks").task_space
    tasks = draw_test_set(space, N_TASKS, STUMP_TRACKS_SEED)
    doc = {
        "name": "stump-tracks",
        "description": (
            f"{N_TASKS} Stump Tracks test tasks drawn uniformly over the task space with "
            "numpy.random.default_rng(seed).random((n, 2)) mapped to the box; each task is "
            "[stump_height, obstacle_spacing] (height first, then spacing)"
        ),
        "generated_by": "scripts/make_test_set.py",
        "seed": STUMP_TRACKS_SEED,
        "task_space": space.to_dict(),
    }
    head = json.dumps(doc, indent=1)[:-2]  # without the closing brace
    rows = ",\n".join("  " + json.dumps([float(x) for x in task]) for task in tasks)
    return f'{head},\n "tasks": [\n{rows}\n ]\n}}\n'


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="verify the stored file only")
    args = parser.parse_args()
    text = build()
    if args.check:
        same = OUT.is_file() and OUT.read_text(encoding="utf-8") == text
        print(f"{OUT}: {'up to date' if same else 'DIFFERS from a fresh draw'}")
        return 0 if same else 1
    OUT.write_text(text, encoding="utf-8")
    print(f"wrote {N_TASKS} tasks to {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
