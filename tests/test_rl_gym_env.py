"""``spalp train gym:<ID> --task NAME=LOW:HIGH``: any registered Gymnasium env, SAC or PPO.

Tiny budgets: CartPole-v1 (PPO, its ``gravity`` read at every step) and Pendulum-v1 (SAC, ``g``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from _helpers import rl_cli

pytest.importorskip("stable_baselines3")
pytestmark = pytest.mark.rl

PPO = """
[ppo]
n_steps = 32
batch_size = 16
n_epochs = 1
net_arch = [8]
"""
SAC = """
[sac]
buffer_size = 500
batch_size = 16
learning_starts = 16
net_arch = [8]
device = "cpu"
"""
REST = """
[env]
max_episode_steps = 20
[evaluation]
n_tasks = 3
[logging]
tensorboard = false
"""
FIT = "fit_rate = 4\nk_range = [1, 1]\n"
TINY = PPO + "[teacher.alp-gmm]\n" + FIT + REST


def _train(out, *extra, steps=64, config=None):
    argv = ["train", "gym:CartPole-v1", "--teacher", "alp-gmm", "--steps", str(steps),
            "--eval-every", "32", "--out", str(out), "--no-progress", *extra]  # fmt: skip
    if config is not None:
        argv += ["--config", str(config)]
    return rl_cli(*argv)


@pytest.fixture()
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def test_cartpole_ppo_run_resume_results(tmp_path, tiny, capsys):
    out = tmp_path / "run"
    assert _train(out, "--task", "gravity=8:12", "--threshold", "15", config=tiny) == 0
    assert "mastered" in capsys.readouterr().out
    stored = json.loads((out / "run.json").read_text())
    assert stored["env"] == "gym:CartPole-v1" and stored["algo"] == "ppo"
    spec = stored["gym_env"]
    assert spec["tasks"] == {"gravity": [8.0, 12.0]} and len(spec["test_tasks"]) == 50
    record = json.loads((out / "test_set.json").read_text())
    assert np.allclose(record["sets"]["test"], spec["test_tasks"][:3])
    # Resume without the flags: the run's own tasks; a changed range is refused, naming it.
    assert _train(out, "--task", "gravity=8:13", "--resume", steps=96) == 2
    assert "tasks = {'gravity': [8.0, 13.0]}" in capsys.readouterr().err
    assert _train(out, "--resume", steps=96) == 0
    lines = (out / "evaluation.csv").read_text().splitlines()
    assert lines[0].startswith("step,percent_mastered,return_00") and len(lines) == 4
    from spalp.records import read_run
    from spalp.rl.reevaluate import evaluate

    assert read_run(out).summary["kind"] == "gym:CartPole-v1"
    assert evaluate(out).returns.shape == (3,)


def test_the_same_from_a_config_file_without_threshold(tmp_path, tiny, capsys):
    config = tmp_path / "gym.toml"
    config.write_text(PPO + REST.replace("[env]\n", '[env]\nid = "gym:CartPole-v1"\n')
                      + "[env.task]\nforce_mag = [5.0, 15.0]\n")  # fmt: skip
    out = tmp_path / "run"
    argv = ["train", "--teacher", "random", "--steps", "64", "--eval-every", "32", "--out",
            str(out), "--no-progress", "--config", str(config)]  # fmt: skip
    assert rl_cli(*argv) == 0
    assert "mean return" in capsys.readouterr().out
    assert (out / "evaluation.csv").read_text().startswith("step,mean_return,return_00")
    assert rl_cli(*argv, "--resume") == 0  # a finished run: nothing to do, still readable
    from spalp.plots import plot_dir

    with pytest.warns(UserWarning, match="mixtures.png skipped"):
        written = plot_dir(out, tmp_path / "plots")
    assert any(p.name == "eval_curve.png" for p in written)


def test_own_test_set_file_and_the_python_call(tmp_path, tiny):
    from spalp.rl.gym_profiles import gym_profile
    from spalp.rl.train import train

    tasks = tmp_path / "tasks.json"
    tasks.write_text(json.dumps({"tasks": [[8.5], [10.0], [11.5]]}))
    profile = gym_profile("Pendulum-v1", {"g": (8.0, 12.0)}, test_set=tasks, return_range=(-400, 0))
    assert profile.algo == "sac" and profile.test_tasks.shape == (3, 1)
    config = tmp_path / "sac.toml"
    config.write_text(SAC + "[teacher.spalp]\n" + FIT + REST)
    out = train(profile, "spalp", steps=100, eval_every=50, out=tmp_path / "run",
                config=str(config), progress=False)  # fmt: skip
    stored = json.loads((out / "run.json").read_text())
    assert stored["gym_env"]["test_tasks"] == [[8.5], [10.0], [11.5]]
    assert stored["teacher_options"]["reward_range"] == [-400, 0]
    rows = (out / "evaluation.csv").read_text().splitlines()
    assert rows[0] == "step,mean_return,return_00,return_01,return_02" and len(rows) == 3
