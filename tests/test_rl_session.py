"""Tests of a training session's setup: torch threads, warnings about futile settings, output."""

from __future__ import annotations

import os
import warnings

import pytest

pytestmark = pytest.mark.rl

pytest.importorskip("stable_baselines3")
pytest.importorskip("gymnasium")

import torch  # noqa: E402
from stable_baselines3 import SAC  # noqa: E402

from _helpers import TINY_TRAIN_CONFIG as TINY  # noqa: E402
from _helpers import rl_cli  # noqa: E402
from spalp import TaskSpace  # noqa: E402
from spalp.rl.eval_logs import EvaluationLog  # noqa: E402
from spalp.rl.preflight import (  # noqa: E402
    NoGradientStepWarning,
    NoTeacherFitWarning,
    TrainingSetupWarning,
    episodes_lower_bound,
    warn_futile_settings,
)
from spalp.teachers import make  # noqa: E402

os.environ.setdefault("OMP_NUM_THREADS", "1")

# With TINY_TRAIN_CONFIG (tests/_helpers.py), 100 steps stay below learning_starts (200)
# and give at most 1 episode (60 steps) of the 10 before a fit.


@pytest.fixture
def tiny_config(tmp_path):
    pytest.importorskip("Box2D")
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def _train(out, config, teacher="random", **kw):
    from spalp.rl.train import train

    kw = {"steps": 100, "eval_every": 100, "progress": False, **kw}
    return train("stump-tracks", teacher, out=out, config=config, **kw)


# ---------------------------------------------------------------------- torch threads
def test_training_runs_with_one_torch_thread_unless_told(tmp_path, tiny_config, monkeypatch):
    seen = []
    learn = SAC.learn

    def spy(self, *args, **kwargs):
        seen.append(torch.get_num_threads())
        return learn(self, *args, **kwargs)

    monkeypatch.setattr(SAC, "learn", spy)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        config = {"sac": {"learning_starts": 50, "net_arch": [8], "device": "cpu"},
                  "env": {"max_episode_steps": 60}, "evaluation": {"n_tasks": 1}}  # fmt: skip
        with warnings.catch_warnings():
            warnings.simplefilter("error", TrainingSetupWarning)  # this run is not futile
            _train(tmp_path / "a", config)
            assert torch.get_num_threads() == 2  # restored after the run
            _train(tmp_path / "b", config, torch_threads=2)
    finally:
        torch.set_num_threads(before)
    assert seen == [1, 2]
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="torch_threads must be a positive integer"):
            _train(tmp_path / "c", config, torch_threads=bad)
    assert not (tmp_path / "c").exists()


def test_torch_threads_flag(tmp_path, tiny_config, capsys):
    argv = ["train", "stump-tracks", "--teacher", "random", "--steps", "10", "--eval-every", "5",
            "--out", str(tmp_path / "r"), "--config", str(tiny_config), "--no-progress"]
    assert rl_cli(*argv, "--torch-threads", "0") == 2
    assert "torch_threads must be a positive integer" in capsys.readouterr().err


# ---------------------------------------------------------------------- futile settings
def test_futile_settings_warn_before_anything_is_written(tmp_path, tiny_config):
    with pytest.warns(TrainingSetupWarning) as record:
        _train(tmp_path / "run", tiny_config, teacher="alp-gmm")
    ours = [w for w in record if isinstance(w.message, TrainingSetupWarning)]
    kinds = {type(w.message) for w in ours}  # (a stray ResourceWarning of a GC'd env may join)
    assert kinds == {NoGradientStepWarning, NoTeacherFitWarning}
    texts = " ".join(str(w.message) for w in ours)
    assert "learning_starts = 200" in texts and "steps = 100" in texts
    assert "after 10 episodes ([teacher] fit_rate)" in texts and "only 1 episode(s)" in texts
    # The warnings come before the run writes anything: as errors, they leave no directory.
    with warnings.catch_warnings():
        warnings.simplefilter("error", TrainingSetupWarning)
        with pytest.raises(NoGradientStepWarning):
            _train(tmp_path / "refused", tiny_config, teacher="alp-gmm")
    assert not (tmp_path / "refused").exists()


def _warnings(teacher, **kw):
    args = {"steps": 600, "start": 0, "n_envs": 2, "learning_starts": 100,
            "max_episode_steps": 60, "teacher": teacher, **kw}  # fmt: skip
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        warn_futile_settings(**args)
    return [type(w.message) for w in record]


def test_the_futile_settings_rules():
    space = TaskSpace.unit(2)
    alp = make("alp-gmm", space, seed=0, fit_rate=10)
    assert episodes_lower_bound(600, 2, 60) == 10 and episodes_lower_bound(599, 2, 60) == 8
    assert _warnings(alp) == []  # 2 workers x 300 steps: at least 10 episodes of 60 steps
    assert _warnings(alp, steps=599) == [NoTeacherFitWarning]
    assert _warnings(alp, learning_starts=600) == [NoGradientStepWarning]
    assert _warnings(alp, learning_starts=599) == []  # SB3 trains once steps > learning_starts
    assert _warnings(alp, steps=599, max_episode_steps=None) == []  # no limit: no estimate
    assert _warnings(make("random", space, seed=0), steps=240) == []  # no fit to wait for
    spalp = make("spalp", space, seed=0, fit_rate=10, reward_range=(0, 1))
    assert _warnings(spalp, steps=240) == [NoTeacherFitWarning]
    early = make("alp-gmm", space, seed=0, fit_rate=10, bootstrap=4)
    assert _warnings(early, steps=240) == []  # the first fit comes after `bootstrap` episodes
    # A resumed teacher counts the episodes it has seen; a fitted one warns no more.
    for _ in range(8):
        alp.update(alp.sample(), reward=0.0)
    assert _warnings(alp, steps=720, start=600) == []  # 8 seen + 2 more
    assert _warnings(alp, steps=719, start=600) == [NoTeacherFitWarning]
    for _ in range(2):
        alp.update(alp.sample(), reward=1.0)
    assert alp.fits_ and _warnings(alp, steps=601, start=600) == []


# ---------------------------------------------------------------------- what the CLI prints
def test_cli_prints_warnings_and_the_final_evaluation(tmp_path, tiny_config, capsys):
    out = tmp_path / "run"
    argv = ["train", "stump-tracks", "--teacher", "alp-gmm", "--steps", "100", "--eval-every",
            "100", "--out", str(out), "--config", str(tiny_config), "--no-progress"]  # fmt: skip
    assert rl_cli(*argv) == 0
    printed = capsys.readouterr()
    assert printed.err.count("spalp train: warning: ") == 2
    assert "no gradient step will run" in printed.err and "like 'random'" in printed.err
    log = EvaluationLog(out / "evaluation.csv", 2)
    final = f"final evaluation (step 100): {log.summary(log.rows()[-1])}"
    assert final in printed.out.splitlines() and "% mastered (" in final
    # A resumed run with nothing left to do still says where it stands.
    assert rl_cli(*argv, "--resume") == 0
    assert final in capsys.readouterr().out.splitlines()

    assert rl_cli("evaluate", str(out)) == 0
    printed = capsys.readouterr()
    assert "evaluating the newest checkpoint of" in printed.err and "2/2" in printed.err
    assert printed.out.startswith("step 100 (newest checkpoint): ")
    assert "% mastered (" in printed.out
    assert rl_cli("evaluate", str(out), "--no-progress") == 0
    assert capsys.readouterr().err == ""
