"""RL run kinds in a sweep: a tiny Stump Tracks sweep, its summary, the resume of a killed run."""

from __future__ import annotations

import json
import os

import pytest

pytest.importorskip("spalp.rl.train")
pytest.importorskip("stable_baselines3")
pytest.importorskip("Box2D")

from spalp.cli import main
from spalp.experiments.rl_runs import rl_summary

pytestmark = pytest.mark.rl
os.environ.setdefault("OMP_NUM_THREADS", "1")

CFG = """\
kind = "stump-tracks"
length = 400
seeds = [0]
teachers = ["random", {name = "spalp", reward_bound = -0.2, fit_rate = 10}]
[env]
max_episode_steps = 60
[train]
eval_every = 200
[train.config.sac]
buffer_size = 5000
batch_size = 32
learning_starts = 100
net_arch = [16, 16]
device = "cpu"
[train.config.evaluation]
n_tasks = 2
max_episode_steps = 40
[train.config.checkpoint]
keep_models = 0
[train.config.logging]
tensorboard = false
"""


def test_stump_tracks_sweep_and_resume_of_an_interrupted_run(tmp_path, capsys):
    cfg = tmp_path / "rl.toml"
    cfg.write_text(CFG)
    out = tmp_path / "out"
    argv = ["sweep", str(cfg), "--out", str(out), "--jobs", "1", "--quiet"]
    assert main(argv) == 0
    assert "2/2 runs finished" in capsys.readouterr().out
    run = out / "runs/stump-tracks/spalp-rb-0.2/seed0"
    summary = json.loads((run / "summary.json").read_text())
    assert summary["final_step"] == 400 and summary["n_evaluations"] == 2
    assert 0 <= summary["final_mastered"] <= summary["best_mastered"] <= 100
    settings = json.loads((run / "train/run.json").read_text())
    assert settings["teacher_options"]["fit_rate"] == 10 and settings["reward_bound"] == -0.2
    assert settings["config"]["env"] == {"max_episode_steps": 60}

    # Simulate a sweep killed after the run's 200-step checkpoint: no summary, newest
    # checkpoint at 200. The rerun resumes it (train(resume=True)) instead of starting over.
    ckpt = run / "train/checkpoints"
    for name in ("model_400.zip", "teacher_400.npz", "state_400.json"):
        (ckpt / name).unlink()
    (ckpt / "latest.json").write_text(json.dumps({"step": 200, "state": "state_200.json"}))
    (run / "summary.json").unlink()
    kept = (ckpt / "model_200.zip").stat().st_mtime_ns
    assert main(argv) == 0
    assert "1 already done" in capsys.readouterr().out
    assert (ckpt / "model_200.zip").stat().st_mtime_ns == kept  # not redone from scratch
    assert (ckpt / "model_400.zip").is_file()
    resumed = json.loads((run / "summary.json").read_text())
    assert resumed["final_step"] == 400 and resumed["n_evaluations"] == 2
    assert rl_summary(run / "train")["final_step"] == 400
