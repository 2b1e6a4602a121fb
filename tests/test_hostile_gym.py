"""Hostile input to ``spalp train gym:<ID>``: each bad value is one line naming its flag, and a
refused run leaves no directory."""

from __future__ import annotations

import pytest

from _helpers import rl_cli

pytest.importorskip("gymnasium")


def _refused(capsys, tmp_path, *argv: str) -> str:
    out = tmp_path / "run"
    code = rl_cli("train", *argv, "--teacher", "random", "--steps", "64", "--eval-every", "32",
                  "--out", str(out), "--no-progress")  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert not out.exists()
    assert "Traceback" not in err
    return err.splitlines()[-1]


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--task", "gravity=8"], "--task gravity must be LOW:HIGH"),
        (["--task", "gravity"], "--task must be NAME=LOW:HIGH"),
        (["--task", "gravity=12:8"], "needs LOW < HIGH"),
        (["--task", "gravity=8:nan"], "needs finite bounds"),
        (["--task", "gravity=-inf:8"], "needs finite bounds"),
        (["--task", "=8:12"], "--task must be NAME=LOW:HIGH"),
        (["--task", "__class__=1:2"], "not a public attribute name"),
        (["--task", "gravity=8:12", "--task", "gravity=1:2"], "must be unique"),
        (["--task", "gravty=8:12"], "has no attribute 'gravty'; its numeric attributes: force_mag"),
        (["--task", "kinematics_integrator=1:2"], "not a number a task can set"),
        (["--task", "gravity=8:12", "--algo", "sac"], "--algo sac needs a continuous"),
        (["--task", "gravity=8:12", "--return-range", "1:1"], "--return-range needs LOW < HIGH"),
        (["--task", "gravity=8:12", "--threshold", "nan"], "threshold must be"),
        (["--task", "gravity=8:12", "--test-set", "/no/such/file.json"], "cannot read it"),
        ([], "needs its task parameters: --task NAME=LOW:HIGH"),
    ],
)
def test_bad_cartpole_flags(capsys, tmp_path, argv, match):
    assert match in _refused(capsys, tmp_path, "gym:CartPole-v1", *argv)


@pytest.mark.parametrize(
    ("env", "match"),
    [
        ("gym:CartPol-v1", "not a registered Gymnasium id"),
        ("gym:CartPol-v1", "did you mean gym:CartPole-v1"),
        ("gym:", "gym: needs a Gymnasium id after it"),
        ("CartPole-v1", "gym:CartPole-v1 --task NAME=LOW:HIGH"),
    ],
)
def test_bad_env_ids(capsys, tmp_path, env, match):
    assert match in _refused(capsys, tmp_path, env, "--task", "gravity=8:12")


def test_gym_flags_refused_for_a_profile(capsys, tmp_path):
    err = _refused(capsys, tmp_path, "point-mass", "--task", "gate_width=1:2")
    assert "apply to gym:<ID> envs only" in err


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("[1", "is not a JSON text file"),
        ("[]", "non-empty 'tasks' list"),
        ('{"tasks": []}', "non-empty 'tasks' list"),
        ('{"tasks": [[9.0, 1.0]]}', "task 0 must be a list of 1 numbers"),
        ('{"tasks": [[true]]}', "task 0 must hold numbers"),
        ('{"tasks": [[20.0]]}', "outside the task space"),
        ('{"tasks": [[9.0]], "task_space": {"low": [0], "high": [1], "names": ["g"]}}', "declares"),
    ],
)
def test_bad_test_set_files(capsys, tmp_path, content, match):
    path = tmp_path / "tasks.json"
    path.write_text(content)
    err = _refused(capsys, tmp_path, "gym:CartPole-v1", "--task", "gravity=8:12",
                   "--test-set", str(path))  # fmt: skip
    assert match in err and str(path) in err


def test_bad_config_tasks(capsys, tmp_path):
    config = tmp_path / "c.toml"
    config.write_text('[env]\nid = "gym:CartPole-v1"\n[env.task]\ngravity = [8.0]\n')
    err = _refused(capsys, tmp_path, "--config", str(config))
    assert "gravity must be [LOW, HIGH]" in err
    config.write_text('[env]\nid = "gym:CartPole-v1"\n[env.task]\ngravity = [8.0, 9.0]\n')
    err = _refused(capsys, tmp_path, "gym:Pendulum-v1", "--config", str(config))
    assert "[env] id is 'gym:CartPole-v1'" in err
    err = _refused(capsys, tmp_path, "--config", str(config), "--task", "gravity=1:2")
    assert "given twice" in err


def test_a_teacher_that_needs_the_return_range_says_so(capsys, tmp_path):
    out = tmp_path / "run"
    argv = ["gym:CartPole-v1", "--task", "gravity=8:12", "--teacher", "spalp", "--steps", "64"]
    code = rl_cli("train", *argv, "--eval-every", "32", "--out", str(out), "--no-progress")
    assert code == 2 and not out.exists()
    assert "pass --return-range LOW:HIGH" in capsys.readouterr().err
