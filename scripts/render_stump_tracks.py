"""Render two Stump Tracks tasks to PNG files for the documentation.

Usage::

    .venv/bin/python scripts/render_stump_tracks.py [--out docs/images] [--seed 0]

Writes ``stump_tracks_low.png`` (task (0.5, 5): low stumps, far apart) and
``stump_tracks_high.png`` (task (2.5, 1): high stumps, close together), each a 600 x 400 RGB frame
taken after a few steps with zero torque, so the walker has settled on its legs.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

# Headless rendering: pygame must not try to open a window.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

TASKS = {"low": (0.5, 5.0), "high": (2.5, 1.0)}
N_SETTLE_STEPS = 30  # zero-torque steps before the frame is taken


def render_task(task: tuple[float, float], seed: int):
    """Return the ``(400, 600, 3)`` uint8 frame of ``task`` after the settling steps."""
    import numpy as np

    from spalp.envs.stump_tracks import StumpTracksEnv

    env = StumpTracksEnv(render_mode="rgb_array")
    try:
        env.reset(seed=seed, options={"task": task})
        for _ in range(N_SETTLE_STEPS):
            env.step(np.zeros(4, dtype=np.float32))
        return env.render()
    finally:
        env.close()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/images"), help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="reset seed (terrain and push)")
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    args.out.mkdir(parents=True, exist_ok=True)
    for name, task in TASKS.items():
        frame = render_task(task, args.seed)
        path = args.out / f"stump_tracks_{name}.png"
        plt.imsave(path, frame)
        print(f"task {task}: wrote {path} ({frame.shape[1]}x{frame.shape[0]})")


if __name__ == "__main__":
    main()
