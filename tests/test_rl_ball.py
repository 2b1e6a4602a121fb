"""Tests of SAC training on ball catching: profile, test sets, hold-position start, catch rates."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest

pytestmark = [pytest.mark.rl, pytest.mark.mujoco]

os.environ.setdefault("OMP_NUM_THREADS", "1")
pytest.importorskip("mujoco")
pytest.importorskip("stable_baselines3")
gym = pytest.importorskip("gymnasium")

from stable_baselines3 import SAC  # noqa: E402

import spalp.envs  # noqa: E402, F401 - registers spalp/BallCatching-v0
from _helpers import rl_cli  # noqa: E402
from spalp.envs import ball_catching as bc  # noqa: E402
from spalp.rl.config import load_config, resolve_config  # noqa: E402
from spalp.rl.evaluation import (  # noqa: E402
    BALL_CATCHING_TARGET_SEED,
    BALL_CATCHING_UNIFORM_SEED,
    EvaluationResult,
    RateLog,
    SuccessEvaluation,
    draw_test_set,
    evaluate_tasks,
    load_test_set,
    sac_predictor,
)
from spalp.rl.profiles import BALL_CATCHING_RETURN_RANGE, get_profile  # noqa: E402
from spalp.rl.sac import init_hold_position, sac_kwargs  # noqa: E402
from spalp.rl.teachers import make_teacher, teacher_options  # noqa: E402

COLUMNS = [
    "step", "catch_rate_target", "catch_rate_uniform", "mean_return_target", "mean_return_uniform",
]  # fmt: skip

TINY = """
[sac]
buffer_size = 2000
batch_size = 32
learning_starts = 200
device = "cpu"

[evaluation]
n_tasks = 4
"""


def fresh_model(profile, seed: int = 0) -> SAC:
    cfg = resolve_config(profile.sac, {"sac": {"device": "cpu"}})
    env = gym.make(profile.env_id)
    return SAC("MlpPolicy", env, seed=seed, device="cpu", **sac_kwargs(cfg, 1))


# ---------------------------------------------------------------------- profile and test sets
def test_profile_lookup_and_defaults():
    profile = get_profile("ball-catching")
    assert get_profile("spalp/BallCatching-v0") is profile
    assert profile.task_space == bc.TASK_SPACE
    assert profile.reward_range == BALL_CATCHING_RETURN_RANGE == bc.RETURN_RANGE
    assert profile.metric == "success" and profile.hold_position_init
    assert not profile.deterministic_eval  # the original evaluates the stochastic policy
    sac = resolve_config(profile.sac)["sac"]
    assert sac["gamma"] == 0.995 and sac["net_arch"] == [64, 64, 64]
    assert sac["activation"] == "tanh" and sac["learning_rate"] == 3e-4
    assert sac["buffer_size"] == 100_000 and sac["learning_starts"] == 1000
    assert sac["batch_size"] == 512 and sac["train_freq"] == 1 and sac["gradient_steps"] == 1
    assert sac["ent_coef"] == "auto"


def test_teacher_options():
    profile = get_profile("ball-catching")
    cfg = resolve_config(profile.sac)
    spalp_opts = teacher_options(profile, "spalp", None, cfg)
    assert spalp_opts["fit_rate"] == 200 and spalp_opts["reward_bound"] == -0.1
    assert spalp_opts["reward_range"] == (-35.0, 95.0)
    assert teacher_options(profile, "spalp", -0.2, cfg)["reward_bound"] == -0.2
    alp = teacher_options(profile, "alp-gmm", None, cfg)
    assert alp["fit_rate"] == 200 and "random_ratio" not in alp and "max_history" not in alp
    # The original's other ALP-GMM settings are options (documented in docs/ball_catching.md).
    original = {"teacher": {"alp-gmm": {"random_ratio": 0.3, "max_history": 1000}}}
    alp = teacher_options(profile, "alp-gmm", None, resolve_config(profile.sac, original))
    assert alp["random_ratio"] == 0.3 and alp["max_history"] == 1000 and alp["fit_rate"] == 200
    teacher = make_teacher(profile, "alp-gmm", alp, seed=0)
    assert teacher.random_ratio == 0.3 and teacher.fit_rate == 200
    assert "fit_rate" not in teacher_options(profile, "random", None, cfg)


def test_evaluation_deterministic_option():
    assert load_config({"evaluation": {"deterministic": True}})["evaluation"]["deterministic"]
    with pytest.raises(ValueError, match="deterministic must be"):
        load_config({"evaluation": {"deterministic": "yes"}})


def test_test_sets_are_the_documented_draws():
    target, meta = load_test_set("ball_catching_target_test_set.json")
    uniform, meta_u = load_test_set("ball_catching_uniform_test_set.json")
    assert target.shape == uniform.shape == (200, 3)
    assert meta["seed"] == BALL_CATCHING_TARGET_SEED
    assert meta_u["seed"] == BALL_CATCHING_UNIFORM_SEED
    expected = bc.sample_target_context(np.random.default_rng(BALL_CATCHING_TARGET_SEED), 200)
    np.testing.assert_array_equal(target, expected)
    np.testing.assert_array_equal(
        uniform, draw_test_set(bc.TASK_SPACE, 200, BALL_CATCHING_UNIFORM_SEED)
    )


# ---------------------------------------------------------------------- policy start
def test_hold_position_init_gives_zero_mean_actions():
    profile = get_profile("ball-catching")
    model = fresh_model(profile)
    rng = np.random.default_rng(0)
    obs = rng.uniform(-10.0, 10.0, size=(64, 21)).astype(np.float32)
    assert np.abs(model.predict(obs, deterministic=True)[0]).max() > 0  # not zero by chance
    init_hold_position(model)
    actions = model.predict(obs, deterministic=True)[0]
    assert actions.shape == (64, 5)
    assert np.all(actions == 0.0)
    # The stochastic policy still explores around the zero mean.
    sampled = sac_predictor(model, deterministic=False, rng=np.random.default_rng(1))(obs)
    assert np.abs(sampled).max() > 0
    assert np.all(np.abs(sampled) <= model.action_space.high)


def test_stochastic_predictor_follows_its_generator():
    model = fresh_model(get_profile("ball-catching"))
    obs = np.random.default_rng(0).normal(size=(8, 21)).astype(np.float32)
    a = sac_predictor(model, deterministic=False, rng=np.random.default_rng(5))(obs)
    b = sac_predictor(model, deterministic=False, rng=np.random.default_rng(5))(obs)
    c = sac_predictor(model, deterministic=False, rng=np.random.default_rng(6))(obs)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    with pytest.raises(ValueError, match="Generator"):
        sac_predictor(model, deterministic=False)


# ---------------------------------------------------------------------- evaluation
def test_success_evaluation_of_holding_still():
    tasks, _ = load_test_set("ball_catching_target_test_set.json")
    easy = bc.sample_easy_context(np.random.default_rng(0), 6)
    def zero(obs):
        return np.zeros((len(obs), 5))
    results = {
        "target": evaluate_tasks(zero, lambda: gym.make("spalp/BallCatching-v0"), tasks[:6]),
        "easy": evaluate_tasks(zero, lambda: gym.make("spalp/BallCatching-v0"), easy),
    }
    assert results["target"].successes is not None and not results["target"].mastered.any()
    ev = SuccessEvaluation(results, prefix="catch_rate")
    assert ev.rates()["catch_rate_easy"] > 50.0  # holding still catches most easy throws
    assert ev.success_rate == results["target"].success_rate
    assert list(ev.scalars()) == [
        "catch_rate_target", "catch_rate_easy", "mean_return_target", "mean_return_easy",
    ]  # fmt: skip


def test_rate_log(tmp_path):
    log = RateLog(tmp_path / "e.csv", ["target", "uniform"], prefix="catch_rate")
    def res(s):
        return EvaluationResult(np.ones(4), np.zeros(4, bool), np.array(s, bool))
    sets = {"target": res([1, 0, 0, 0]), "uniform": res([1, 1, 0, 0])}
    ev = SuccessEvaluation(sets, "catch_rate")
    for step in (100, 200, 300):
        log.append(step, ev)
    rows = log.rows()
    assert list(rows[0]) == COLUMNS and [r["step"] for r in rows] == [100, 200, 300]
    assert rows[0]["catch_rate_target"] == 25.0 and rows[0]["catch_rate_uniform"] == 50.0
    assert log.truncate_after(200) == 1 and len(log.rows()) == 2
    with pytest.raises(ValueError, match="expects"):
        log.append(400, SuccessEvaluation({"target": res([1, 0, 0, 0])}, "catch_rate"))
    with pytest.raises(ValueError, match="columns"):
        RateLog(tmp_path / "e.csv", ["target"], prefix="catch_rate")
    with pytest.raises(ValueError, match="is_success"):
        SuccessEvaluation({"target": EvaluationResult(np.ones(2), np.zeros(2, bool))})


# ---------------------------------------------------------------------- end to end
def test_smoke_training_and_evaluate(tmp_path, capsys):
    config = tmp_path / "tiny.toml"
    config.write_text(TINY, encoding="utf-8")
    out = tmp_path / "run"
    code = rl_cli(
        "train", "ball-catching", "--teacher", "spalp", "--steps", "300", "--eval-every", "150",
        "--seed", "3", "--out", str(out), "--config", str(config), "--no-progress",
    )  # fmt: skip
    assert code == 0
    with (out / "evaluation.csv").open(newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert reader.fieldnames == COLUMNS
    assert [int(r["step"]) for r in rows] == [150, 300]
    for row in rows:
        for key in COLUMNS[1:3]:
            assert 0.0 <= float(row[key]) <= 100.0
            assert float(row[key]) * 4 / 100 == pytest.approx(round(float(row[key]) * 4 / 100))
    run = json.loads((out / "run.json").read_text())
    assert run["teacher_options"]["fit_rate"] == 200
    assert run["teacher_options"]["reward_bound"] == -0.1
    assert run["resolved_config"]["sac"]["net_arch"] == [64, 64, 64]
    ckpt = out / "checkpoints"
    assert (ckpt / "model_300.zip").is_file() and (ckpt / "teacher_300.npz").is_file()
    # Before learning_starts (200) no gradient step ran: the saved policy still holds position.
    early = SAC.load(ckpt / "model_150.zip", device="cpu")
    obs = np.random.default_rng(0).uniform(-5, 5, size=(16, 21)).astype(np.float32)
    assert np.all(early.predict(obs, deterministic=True)[0] == 0.0)
    # After 100 gradient steps it moves.
    late = SAC.load(ckpt / "model_300.zip", device="cpu")
    assert np.abs(late.predict(obs, deterministic=True)[0]).max() > 0

    capsys.readouterr()
    assert rl_cli("evaluate", str(out)) == 0
    printed = capsys.readouterr()
    assert "step 300 (newest checkpoint): catch rate (target) " in printed.out
    assert "/4 episodes)" in printed.out
    assert "catch rate (uniform) " in printed.out and "mastered" not in printed.out
    assert "evaluating target" in printed.err and "evaluating uniform" in printed.err
    with (out / "reevaluation.csv").open(newline="") as f:
        reader = csv.DictReader(f)
        again = list(reader)
    assert reader.fieldnames == COLUMNS and [int(r["step"]) for r in again] == [300]
    # Same model, same seed, same generator: re-evaluation reproduces the last row.
    assert again[0] == rows[-1]

    # Resuming continues the trained policy (no second hold-position reset) and the CSV.
    code = rl_cli(
        "train", "ball-catching", "--teacher", "spalp", "--steps", "400", "--eval-every", "150",
        "--seed", "3", "--out", str(out), "--resume", "--no-progress",
    )  # fmt: skip
    assert code == 0
    with (out / "evaluation.csv").open(newline="") as f:
        assert [int(r["step"]) for r in csv.DictReader(f)] == [150, 300, 400]
    resumed = SAC.load(ckpt / "model_400.zip", device="cpu")
    assert np.abs(resumed.predict(obs, deterministic=True)[0]).max() > 0
