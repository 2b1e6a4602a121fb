"""The toy profile: what each teacher is given on the hypercube (spalp.experiments.toy)."""

from __future__ import annotations

import numpy as np
import pytest

from spalp.envs.hypercube import HypercubeEnv
from spalp.experiments.runs import RunSpec
from spalp.experiments.toy import TOY_PROFILE, make_toy_teacher, toy_options
from spalp.teachers import available

HEAVY = {"goal-gan", "setter-solver"}  # torch teachers


def _spec(name: str, env: dict, options: dict | None = None) -> RunSpec:
    return RunSpec(kind="toy", env=env, teacher={"name": name, "options": options or {}},
                   seed=3, episodes=10)  # fmt: skip


def test_profile_names_registered_teachers_only():
    assert set(TOY_PROFILE) <= set(available())


def test_thresholds_are_the_mastery_level():
    env = HypercubeEnv(dims=2, cubes_per_dim=10, threshold=60.0, cap=80.0)
    for name, key in (("adr", "max_reward_thr"), ("goal-gan", "success_threshold"),
                      ("setter-solver", "success_threshold"), ("spdl", "perf_lb"),
                      ("currot", "perf_lb")):  # fmt: skip
        assert toy_options(name, env)[key] == pytest.approx(0.75), name


def test_targets_match_the_uniform_cube_and_starts_the_corner_cube():
    env = HypercubeEnv(dims=2, cubes_per_dim=20, task_dims=4)
    spdl = toy_options("spdl", env)
    assert spdl["target_mean"] == [0.5] * 4
    np.testing.assert_allclose(spdl["target_std"], np.full(4, np.sqrt(1 / 12)))
    # The corner cube (width 0.05) in the relevant dimensions; irrelevant ones stay uniform.
    np.testing.assert_allclose(spdl["init_mean"], [0.025, 0.025, 0.5, 0.5])
    np.testing.assert_allclose(spdl["init_std"], [0.025, 0.025, np.sqrt(1 / 12), np.sqrt(1 / 12)])
    assert toy_options("adr", env)["init_task"] == spdl["init_mean"]
    assert toy_options("goal-gan", env)["initial_mean"] == spdl["init_mean"]


def test_run_options_override_the_profile_and_unprofiled_teachers_get_none():
    env = HypercubeEnv(dims=2, cubes_per_dim=10)
    assert toy_options("adr", env, {"max_reward_thr": 0.5})["max_reward_thr"] == 0.5
    assert toy_options("adr", env, {"max_reward_thr": 0.5})["min_reward_thr"] == 0.0
    assert toy_options("alp-gmm", env) == {}
    assert toy_options("riac", env, {"max_region_size": 50}) == {"max_region_size": 50}


def test_the_profile_leaves_the_spec_untouched():
    spec = _spec("adr", {"dims": 2, "cubes_per_dim": 10}, {"queue_len": 5})
    make_toy_teacher(spec, HypercubeEnv(**spec.env))
    assert spec.teacher["options"] == {"queue_len": 5}


@pytest.mark.parametrize("env", [{"dims": 2, "cubes_per_dim": 10},
                                 {"dims": 3, "cubes_per_dim": 5, "growth": "sigmoid"},
                                 {"dims": 2, "cubes_per_dim": 20, "task_dims": 4}])  # fmt: skip
@pytest.mark.parametrize("name", sorted(available()))
def test_every_teacher_runs_on_the_toy(name, env):
    if name in HEAVY:
        pytest.importorskip("torch")
    hypercube = HypercubeEnv(**env)
    teacher = make_toy_teacher(_spec(name, env), hypercube)
    for _ in range(60):
        task = teacher.sample()
        assert task.shape == (hypercube.task_dims,)
        assert np.all((task >= 0) & (task <= 1))
        teacher.update(task, hypercube.episode(task))


def test_adr_given_the_corner_masters_cubes_and_without_it_can_stay_stuck():
    """ADR grows a box around its start: from the learnable corner it masters cubes; from a task
    deep in the locked cubes every reward is 0 and its box never grows."""
    def run(options):
        env = HypercubeEnv(dims=2, cubes_per_dim=10)
        teacher = make_toy_teacher(_spec("adr", {"dims": 2, "cubes_per_dim": 10}, options), env)
        for _ in range(3000):
            task = teacher.sample()
            teacher.update(task, env.episode(task))
        return env.score()

    assert run({}) > 0.0
    assert run({"init_task": [0.95, 0.95]}) == 0.0
