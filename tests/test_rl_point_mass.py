"""``spalp train point-mass``: the PPO student, discounted returns, test sets, resume, sweeps."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from _helpers import rl_cli

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO

import spalp.envs.point_mass as pm
from spalp.experiments.runs import RunSpec
from spalp.rl.config import PPO_DEFAULTS, load_config, resolve_config
from spalp.rl.ppo import ppo_kwargs, ppo_predictor
from spalp.rl.profiles import POINT_MASS_TASK_SPACE, get_profile
from spalp.rl.rollouts import evaluate_tasks
from spalp.rl.students import get_student, predictor
from spalp.rl.test_sets import (
    POINT_MASS_TARGET_SEED,
    POINT_MASS_UNIFORM_SEED,
    draw_test_set,
    load_test_set,
)
from spalp.rl.wrappers import TaskQueueWrapper

COLUMNS = [
    "step",
    "success_rate_target",
    "success_rate_uniform",
    "mean_discounted_return_target",
    "mean_discounted_return_uniform",
]
#: Tiny PPO settings: rollouts of 64 steps, one epoch, small networks, 4 test contexts per set.
TINY = """
[ppo]
n_steps = 64
batch_size = 32
n_epochs = 1
net_arch = [16, 16]

[teacher]
fit_rate = 4
k_range = [2, 2]

[evaluation]
n_tasks = 4
"""


def _profile():
    return get_profile("point-mass")


def _rows(path):
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        return reader.fieldnames, list(reader)


# ---------------------------------------------------------------------- profile and settings
def test_profile_matches_the_env_and_the_reference():
    profile = _profile()
    assert profile.task_space == POINT_MASS_TASK_SPACE == pm.TASK_SPACE
    assert profile.algo == "ppo" and profile.return_discount == 0.95
    assert profile.return_name == "mean_discounted_return"
    assert get_profile("stump-tracks").return_name == "mean_return"
    spdl = profile.teacher_options["spdl"]
    np.testing.assert_array_equal(spdl["target_mean"], pm.TARGET_MEAN)
    np.testing.assert_array_equal(spdl["target_std"], pm.TARGET_STD)
    np.testing.assert_array_equal(spdl["init_mean"], pm.INITIAL_MEAN)
    np.testing.assert_array_equal(spdl["init_std"], pm.INITIAL_STD)
    np.testing.assert_array_equal(spdl["std_lower_bound"], pm.STD_LOWER_BOUND)
    assert profile.teacher_options["alp-gmm"] == {
        "random_ratio": 0.3, "fit_rate": 100, "max_history": 500,
    }  # fmt: skip
    assert profile.teacher_options["spalp"]["reward_bound"] == -0.1


def test_ppo_settings_are_the_references():
    kwargs = ppo_kwargs(resolve_config({}, {}))
    assert kwargs["n_steps"] == 2048 and kwargs["n_epochs"] == 8
    assert 2048 // kwargs["batch_size"] == 32  # 32 minibatches
    assert kwargs["gamma"] == 0.95 and kwargs["gae_lambda"] == 0.99
    assert kwargs["vf_coef"] == 1.0 and kwargs["ent_coef"] == 0.0
    assert kwargs["max_grad_norm"] == float("inf")  # no gradient-norm clipping
    assert kwargs["policy_kwargs"]["net_arch"] == [64, 64]
    assert PPO_DEFAULTS["activation"] == "tanh"
    clipped = ppo_kwargs(resolve_config({}, {"ppo": {"max_grad_norm": 0.5}}))
    assert clipped["max_grad_norm"] == 0.5


@pytest.mark.parametrize(
    ("section", "match"),
    [
        ({"n_steps": 1}, "n_steps"),
        ({"batch_size": True}, "batch_size"),
        ({"max_grad_norm": "off"}, "max_grad_norm"),
        ({"activation": "sigmoid"}, "activation"),
        ({"gamma": 1.5}, "gamma"),
        ({"nsteps": 10}, "nsteps"),
    ],
)
def test_bad_ppo_settings_are_refused(section, match):
    with pytest.raises(ValueError, match=match):
        load_config({"ppo": section})


def test_test_sets_are_the_documented_draws():
    target, meta = load_test_set("point_mass_target_test_set.json")
    uniform, meta_u = load_test_set("point_mass_uniform_test_set.json")
    assert target.shape == uniform.shape == (50, 3)
    assert meta["seed"] == POINT_MASS_TARGET_SEED and meta_u["seed"] == POINT_MASS_UNIFORM_SEED
    expected = pm.sample_target_context(np.random.default_rng(POINT_MASS_TARGET_SEED), 50)
    np.testing.assert_array_equal(target, expected)
    np.testing.assert_array_equal(
        uniform, draw_test_set(pm.TASK_SPACE, 50, POINT_MASS_UNIFORM_SEED)
    )
    assert np.all(np.abs(target[:, 0] - 2.5) < 0.05)  # the narrow gate far right


# ---------------------------------------------------------------------- discounted returns
def _constant_policy(action):
    return lambda obs: np.tile(np.asarray(action, dtype=np.float32), (len(obs), 1))


def test_teacher_gets_the_discounted_return():
    task = np.array([0.0, 8.0, 0.0])  # a gate as wide as the wall: no crash
    env = TaskQueueWrapper(pm.PointMassEnv(), discount=0.95)
    env.reset(seed=1, options={"task": task})
    rewards, done, info = [], False, {}
    while not done:
        _, reward, terminated, truncated, info = env.step(np.array([0.0, -3.0]))
        rewards.append(float(reward))
        done = terminated or truncated
    expected = sum(0.95**t * r for t, r in enumerate(rewards))
    assert info["episode_return"] == pytest.approx(expected, rel=1e-12)
    assert info["episode_return"] < sum(rewards)
    with pytest.raises(ValueError, match="discount"):
        TaskQueueWrapper(pm.PointMassEnv(), discount=0.0)


def test_evaluation_returns_are_discounted():
    tasks = np.array([[0.0, 8.0, 0.0], [2.5, 0.5, 0.0]])
    plain = evaluate_tasks(_constant_policy([0.0, -3.0]), pm.PointMassEnv, tasks, seed=4)
    disc = evaluate_tasks(_constant_policy([0.0, -3.0]), pm.PointMassEnv, tasks, seed=4,
                          discount=0.95)  # fmt: skip
    assert np.all(disc.returns < plain.returns) and np.all(disc.returns > 0)
    # The narrow gate at x = 2.5 is missed when going straight down: a crash, no success.
    assert not disc.successes[1]


def test_ppo_predictor_follows_its_generator_and_the_action_box():
    env = pm.PointMassEnv()
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, seed=0, device="cpu",
                policy_kwargs={"net_arch": [8]})  # fmt: skip
    obs = np.random.default_rng(0).uniform(-3, 3, size=(20, 7)).astype(np.float32)
    a = ppo_predictor(model, np.random.default_rng(5))(obs)
    b = predictor(model, deterministic=False, rng=np.random.default_rng(5))(obs)
    c = ppo_predictor(model, np.random.default_rng(6))(obs)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c) and a.shape == (20, 2)
    assert np.all(np.abs(a) <= pm.ACTION_LIMIT)
    mean = predictor(model, deterministic=True, rng=None)(obs)
    np.testing.assert_array_equal(mean, model.predict(obs, deterministic=True)[0])
    with pytest.raises(ValueError, match="unknown algo 'a2c'"):
        get_student("a2c")


# ---------------------------------------------------------------------- training
def test_ppo_training_evaluate_and_resume(tmp_path, capsys):
    config = tmp_path / "tiny.toml"
    config.write_text(TINY, encoding="utf-8")
    out = tmp_path / "run"
    code = rl_cli(
        "train", "point-mass", "--teacher", "alp-gmm", "--algo", "ppo", "--steps", "256",
        "--eval-every", "128", "--seed", "2", "--out", str(out), "--config", str(config),
        "--no-progress",
    )  # fmt: skip
    assert code == 0
    assert "mean discounted return" in capsys.readouterr().out
    fields, rows = _rows(out / "evaluation.csv")
    assert fields == COLUMNS and [int(r["step"]) for r in rows] == [128, 256]
    for row in rows:
        assert float(row["success_rate_target"]) in (0.0, 25.0, 50.0, 75.0, 100.0)
        assert 0.0 <= float(row["mean_discounted_return_target"]) < 20.0
    run = json.loads((out / "run.json").read_text())
    assert run["algo"] == "ppo" and run["resolved_config"]["ppo"]["n_steps"] == 64
    assert run["teacher_options"]["random_ratio"] == 0.3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["algo"] == "ppo" and "final_mean_discounted_return_target" in summary
    model = PPO.load(out / "checkpoints" / "model_256.zip", device="cpu")
    assert model.n_steps == 64

    assert rl_cli("evaluate", str(out), "--no-progress") == 0
    assert "success rate (target)" in capsys.readouterr().out
    _, again = _rows(out / "reevaluation.csv")
    assert again[0] == rows[-1]  # same model, same seed, same generator

    args = ("train", "point-mass", "--teacher", "alp-gmm", "--steps", "384", "--eval-every",
            "128", "--seed", "2", "--out", str(out), "--resume", "--no-progress")  # fmt: skip
    assert rl_cli(*args, "--algo", "sac") == 2
    assert "started with 'ppo'" in capsys.readouterr().err
    assert rl_cli(*args) == 0  # the profile's algo, ppo, is the run's
    _, rows = _rows(out / "evaluation.csv")
    assert [int(r["step"]) for r in rows] == [128, 256, 384]


def test_ppo_refuses_a_replay_buffer(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text(TINY + "\n[checkpoint]\nsave_replay_buffer = true\n", encoding="utf-8")
    code = rl_cli(
        "train", "point-mass", "--teacher", "random", "--steps", "128", "--eval-every", "64",
        "--out", str(tmp_path / "r"), "--config", str(config), "--no-progress",
    )  # fmt: skip
    assert code == 2
    assert "has no replay buffer" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_unknown_algo_flag_is_refused(tmp_path, capsys):
    code = rl_cli(
        "train", "point-mass", "--teacher", "random", "--steps", "128", "--eval-every", "64",
        "--out", str(tmp_path / "r"), "--algo", "dqn",
    )  # fmt: skip
    assert code == 2
    assert "invalid choice: 'dqn'" in capsys.readouterr().err


def test_sweep_specs_take_the_algo():
    from spalp.experiments.rl_runs import check_rl_spec, train_kwargs

    spec = RunSpec(kind="point-mass", env={}, teacher={"name": "random", "options": {}}, seed=0,
                   episodes=4096, options={"algo": "ppo", "eval_every": 2048})  # fmt: skip
    check_rl_spec(spec)
    assert train_kwargs(spec, "x")["algo"] == "ppo"
    bad = RunSpec(kind="point-mass", env={}, teacher={"name": "random", "options": {}}, seed=0,
                  episodes=4096, options={"algo": "trpo"})  # fmt: skip
    with pytest.raises(ValueError, match="algo must be one of"):
        check_rl_spec(bad)


def test_spdl_trains_the_point_mass_with_the_profiles_distributions(tmp_path):
    from spalp.teachers import Teacher

    config = tmp_path / "c.toml"
    spdl = "[teacher.spdl]\nupdate_every = 2\noffset = 1"
    config.write_text(TINY.replace("[teacher]\nfit_rate = 4\nk_range = [2, 2]", spdl))
    out = tmp_path / "run"
    code = rl_cli(
        "train", "point-mass", "--teacher", "spdl", "--steps", "640", "--eval-every", "640",
        "--out", str(out), "--config", str(config), "--no-progress",
    )  # fmt: skip
    assert code == 0
    run = json.loads((out / "run.json").read_text())
    assert run["teacher_options"]["variant"] == "spdl"
    assert run["teacher_options"]["init_mean"] == [0.0, 4.25, 2.0]
    teacher = Teacher.load(out / "checkpoints" / "teacher_640.npz")
    metrics = teacher.metrics()
    assert metrics["n_updates"] >= 2 and metrics["step_kl"] <= 0.05 + 1e-6


def test_every_baseline_runs_in_spalp_toy(tmp_path, capsys):
    from spalp.cli import main

    out = str(tmp_path / "toy")
    code = main(["toy", "--teacher", "spdl", "riac", "covar-gmm", "--episodes", "400",
                 "--seeds", "0", "--jobs", "1", "--quiet", "--out", out])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    for name in ("spdl", "riac", "covar-gmm"):
        assert f"| {name} |" in printed
