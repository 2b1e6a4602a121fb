"""Record the numbers that a behaviour-preserving redesign must reproduce (tests/test_golden.py).

Run once on the code to be preserved, from a checkout of it, e.g. for main at 30dcde2::

    git worktree add /tmp/golden 30dcde2
    PYTHONPATH=/tmp/golden/src python tests/golden/record.py tests/golden/main_30dcde2.json

It runs a short toy sweep (Random, ALP-GMM, SPALP) and a short SAC training on Stump Tracks,
and stores what they wrote: final % mastered, curves, fit records and mixtures of the toy runs;
evaluation returns and the teacher's task/reward stream of the RL run. Files are read in the
layout of the code that wrote them (main at 30dcde2).
"""

from __future__ import annotations

import csv
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

TOY_SWEEP = {
    "kind": "toy", "length": 3000, "seeds": [0, 1],
    "teachers": ["random", "alp-gmm", {"name": "spalp", "reward_bound": -0.3}],
}  # fmt: skip
RL_TRAIN = {"env_id": "stump-tracks", "teacher_name": "alp-gmm", "steps": 1500,
            "eval_every": 500, "n_envs": 2, "seed": 0}  # fmt: skip
RL_CONFIG = {
    "sac": {"buffer_size": 5000, "batch_size": 32, "learning_starts": 200, "net_arch": [16, 16],
            "device": "cpu"},
    "teacher": {"fit_rate": 10},
    "env": {"max_episode_steps": 60},
    "evaluation": {"n_tasks": 2, "max_episode_steps": 40},
}  # fmt: skip


def _csv(path: Path) -> list[dict[str, float]]:
    with path.open(newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def _compact(name: str, array: np.ndarray) -> list:
    """Mixture arrays in full; a fit window ``X`` (250 x (d+1)) as its shape and column sums."""
    if name.endswith("_X"):
        return [list(array.shape), array.astype(np.float64).sum(axis=0).tolist()]
    return array.tolist()


def _toy(out: Path) -> dict:
    from spalp.experiments import toy  # noqa: F401
    from spalp.experiments.config import sweep_config
    from spalp.experiments.sweep import run_sweep

    assert run_sweep(sweep_config(TOY_SWEEP).specs, out, jobs=1, progress=False).ok
    runs = {}
    for run_dir in sorted((out / "runs").glob("*/*/seed*")):
        summary = json.loads((run_dir / "summary.json").read_text())
        rec = {"final_mastered": summary["final_mastered"], "curve": _csv(run_dir / "curve.csv")}
        if (run_dir / "fits.csv").is_file():
            rec["fits"] = _csv(run_dir / "fits.csv")
            with np.load(run_dir / "mixtures.npz") as z:
                rec["mixtures"] = {k: _compact(k, z[k]) for k in sorted(z.files)}
        runs[run_dir.relative_to(out / "runs").as_posix()] = rec
    return runs


def _rl(out: Path) -> dict:
    import torch

    from spalp.rl.train import train
    from spalp.teachers import Teacher

    torch.set_num_threads(1)
    run = train(**RL_TRAIN, out=out, config=RL_CONFIG, progress=False)
    teacher = Teacher.load(run / "checkpoints" / f"teacher_{RL_TRAIN['steps']}.npz")
    n = teacher.history_.n
    return {
        "evaluation": _csv(run / "evaluation.csv"),
        "teacher_tasks": teacher.history_.tasks[:n].tolist(),
        "teacher_rewards": teacher.history_.rewards[:n].tolist(),
        "n_fits": len(teacher.fits_),
    }


def main(path: str) -> None:
    import spalp

    print(f"recording with {spalp.__file__}")
    with tempfile.TemporaryDirectory() as tmp:
        toy, rl = _toy(Path(tmp) / "toy"), _rl(Path(tmp) / "rl")
    data = {"toy_sweep": TOY_SWEEP, "toy": toy, "rl_train": RL_TRAIN, "rl_config": RL_CONFIG}
    data["rl"] = rl
    Path(path).write_text(json.dumps(data, indent=None, sort_keys=True) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main(sys.argv[1])
