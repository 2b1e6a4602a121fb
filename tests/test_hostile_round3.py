"""Round 3 of the hostile-input suite: stopped runs, Ray settings, failure notes of the CLI."""

from __future__ import annotations

import pytest

from spalp.cli import _report_failures
from spalp.experiments import toy  # noqa: F401 (registers the toy run kind)
from spalp.experiments.config import sweep_config
from spalp.experiments.runs import RUN_KINDS, execute_run
from spalp.experiments.sweep import SweepResult

BASE = {"kind": "toy", "length": 100, "seeds": [0], "teachers": ["random"]}


def test_a_stopped_run_writes_no_failed_json(tmp_path, monkeypatch):
    (spec,) = sweep_config(BASE).specs

    def stopped(*args, **kwargs):
        raise SystemExit(143)  # SIGTERM, as Ray turns it into SystemExit

    monkeypatch.setitem(RUN_KINDS, "toy", stopped)
    with pytest.raises(SystemExit):
        execute_run(spec, tmp_path / "run")
    assert not (tmp_path / "run" / "failed.json").exists()


def test_a_run_that_raises_still_writes_failed_json(tmp_path, monkeypatch):
    (spec,) = sweep_config(BASE).specs

    def broken(*args, **kwargs):
        raise ValueError("boom")

    monkeypatch.setitem(RUN_KINDS, "toy", broken)
    with pytest.raises(ValueError, match="boom"):
        execute_run(spec, tmp_path / "run")
    assert (tmp_path / "run" / "failed.json").is_file()


@pytest.mark.parametrize("value", [-1, 2.5, True, "3", 101])
def test_ray_max_retries_is_checked(value):
    with pytest.raises(ValueError, match="max_retries"):
        sweep_config({**BASE, "ray": {"max_retries": value}})


def test_ray_max_retries_reaches_the_backend():
    assert sweep_config({**BASE, "ray": {"max_retries": 0}}).ray == {"max_retries": 0}


def _result(errors):
    (spec,) = sweep_config(BASE).specs
    return SweepResult(specs=[spec], summaries=[], failures=[(spec, e) for e in errors],
                       skipped=0, previously_failed=0)  # fmt: skip


def test_failure_notes_tell_system_failures_from_raised_runs(capsys):
    assert _report_failures(_result(["system failure, not an error of the run (x)"])) == 1
    err = capsys.readouterr().err
    assert "runs them again" in err and "keeps runs that raised failed" not in err
    assert _report_failures(_result(["ValueError('boom')"])) == 1
    err = capsys.readouterr().err
    assert "--retry-failed" in err and "runs them again" not in err


# ------------------------------------------------------------------ spalp train's config file
def _train(tmp_path, config_text, teacher="random", config=None):
    from spalp.cli import main

    if config is None:
        config = tmp_path / "c.toml"
        config.write_text(config_text)
    argv = ["train", "point-mass", "--algo", "ppo", "--teacher", teacher, "--steps", "2048",
            "--eval-every", "2048", "--out", str(tmp_path / "run"),
            "--config", str(config)]  # fmt: skip
    return main(argv)


def test_a_section_of_another_teacher_is_refused(tmp_path, capsys):
    assert _train(tmp_path, "[teacher.alp-gmm]\nfit_rate = 100\n") == 2
    err = capsys.readouterr().err
    assert "[teacher.alp-gmm]" in err and "trains random" in err and "c.toml" in err
    assert not (tmp_path / "run").exists()


def test_a_bad_option_of_the_trained_teacher_names_file_and_section(tmp_path, capsys):
    assert _train(tmp_path, "[teacher.spdl]\nmax_kl = -1\n", teacher="spdl") == 2
    err = capsys.readouterr().err
    assert "c.toml" in err and "[teacher.spdl]" in err and "max_kl" in err
    assert not (tmp_path / "run").exists()


def test_a_config_that_is_a_directory_says_so(tmp_path, capsys):
    assert _train(tmp_path, "", config=tmp_path) == 2
    assert "is a directory" in capsys.readouterr().err


# ------------------------------------------------------------------ the SB3 vec-env glue
def _point_mass_teacher(widen: float = 0.0):
    import gymnasium as gym

    import spalp.envs  # noqa: F401 (registers the ids)
    from spalp import TaskSpace
    from spalp.teachers import make

    env = gym.make("spalp/PointMass-v0")
    space = env.get_wrapper_attr("task_space")
    env.close()
    wider = TaskSpace(space.low, space.high + widen, names=space.names)
    return make("random", wider, seed=0)


def test_the_sb3_glue_refuses_a_teacher_over_another_space():
    pytest.importorskip("stable_baselines3")
    from spalp.rl.vec import make_curriculum_vec_env

    with pytest.raises(ValueError, match="differs from the task space worker 0"):
        make_curriculum_vec_env("spalp/PointMass-v0", _point_mass_teacher(widen=1.0), n_envs=1)
    venv = make_curriculum_vec_env("spalp/PointMass-v0", _point_mass_teacher(), n_envs=1)
    venv.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"seed": 1.5}, "seed"), ({"seed": True}, "seed"), ({"seed": -1}, "seed"),
     ({"env_kwargs": [1]}, "env_kwargs"), ({"n_envs": 2.0}, "n_envs")],
)  # fmt: skip
def test_the_sb3_glue_checks_its_arguments(kwargs, match):
    pytest.importorskip("stable_baselines3")
    from spalp.rl.vec import make_curriculum_vec_env

    with pytest.raises((ValueError, TypeError), match=match):
        make_curriculum_vec_env("spalp/PointMass-v0", _point_mass_teacher(), **kwargs)
