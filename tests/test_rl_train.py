"""Tests of the SAC training command: config, profiles, test set, callbacks, train and resume."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

pytestmark = pytest.mark.rl

pytest.importorskip("stable_baselines3")
pytest.importorskip("gymnasium")

from stable_baselines3 import SAC  # noqa: E402
from stable_baselines3.common.callbacks import CallbackList  # noqa: E402
from stable_baselines3.common.logger import configure  # noqa: E402

from _helpers import TINY_TRAIN_CONFIG as TINY  # noqa: E402
from _helpers import rl_cli  # noqa: E402
from spalp import TaskSpace  # noqa: E402
from spalp.rl.callbacks import (  # noqa: E402
    CurriculumCheckpointCallback,
    TeacherLoggerCallback,
    TestSetEvalCallback,
    TrainingProgressCallback,
    latest_checkpoint,
)
from spalp.rl.config import SAC_DEFAULTS, load_config, resolve_config  # noqa: E402
from spalp.rl.evaluation import (  # noqa: E402
    STUMP_TRACKS_SEED,
    EvaluationLog,
    EvaluationResult,
    draw_test_set,
    evaluate_tasks,
    load_test_set,
)
from spalp.rl.probe import EchoTaskEnv  # noqa: E402
from spalp.rl.profiles import get_profile  # noqa: E402
from spalp.rl.vec import make_curriculum_vec_env  # noqa: E402
from spalp.teachers import Teacher, make  # noqa: E402

os.environ.setdefault("OMP_NUM_THREADS", "1")
SPACE = TaskSpace.unit(2)



# ---------------------------------------------------------------------- config and profiles
def test_reference_sac_defaults():
    assert SAC_DEFAULTS["learning_rate"] == 1e-3 and SAC_DEFAULTS["buffer_size"] == 2_000_000
    assert SAC_DEFAULTS["batch_size"] == 1000 and SAC_DEFAULTS["ent_coef"] == 0.005
    assert SAC_DEFAULTS["learning_starts"] == 10_000 and SAC_DEFAULTS["net_arch"] == [400, 300]
    cfg = resolve_config(get_profile("stump-tracks").sac, {"sac": {"batch_size": 8}})
    assert cfg["sac"]["batch_size"] == 8 and cfg["sac"]["tau"] == 0.005


@pytest.mark.parametrize(
    "suffix,text",
    [
        (".toml", '[sac]\nbatch_size = 7\nent_coef = "auto"\n'),
        (".json", '{"sac": {"batch_size": 7, "ent_coef": "auto"}}'),
        (".yaml", "sac:\n  batch_size: 7\n  ent_coef: auto\n"),
    ],
)
def test_config_formats(tmp_path, suffix, text):
    if suffix == ".yaml":
        pytest.importorskip("yaml")
    path = tmp_path / f"c{suffix}"
    path.write_text(text)
    assert load_config(path) == {"sac": {"batch_size": 7, "ent_coef": "auto"}}


@pytest.mark.parametrize(
    "cfg,match",
    [
        ({"sac": {"batch_sise": 3}}, "unknown key 'batch_sise' in \\[sac\\]; allowed: "),
        ({"sacc": {}}, "unknown section \\[sacc\\]"),
        ({"sac": {"batch_size": 0}}, "batch_size must be a positive integer"),
        ({"sac": {"activation": "gelu"}}, "activation must be one of"),
        ({"sac": {"gamma": True}}, "gamma must be a number"),
        ({"evaluation": {"n_tasks": "all"}}, "n_tasks must be"),
    ],
)
def test_bad_config(cfg, match):
    with pytest.raises(ValueError, match=match):
        load_config(cfg)


def test_bad_config_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[sac\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ValueError, match="unknown format"):
        load_config(_touch(tmp_path))
    with pytest.raises(FileNotFoundError):
        load_config(tmp_path / "missing.toml")


def _touch(tmp_path):
    path = tmp_path / "c.ini"
    path.write_text("")
    return path


def test_profiles():
    profile = get_profile("stump-tracks")
    assert get_profile("spalp/StumpTracks-v0") is profile
    assert profile.reward_range == (-150.0, 350.0) and profile.mastery_threshold == 230.0
    with pytest.raises(ValueError, match=r"unknown environment 'walker'.*stump-tracks"):
        get_profile("walker")
    pytest.importorskip("Box2D")
    from spalp.envs.stump_tracks import StumpTracksEnv

    assert profile.task_space == StumpTracksEnv.TASK_SPACE


# ---------------------------------------------------------------------- test set and CSV
def test_stored_test_set_is_the_documented_draw():
    tasks, meta = load_test_set("stump_tracks_test_set.json")
    profile = get_profile("stump-tracks")
    assert tasks.shape == (50, 2) and meta["seed"] == STUMP_TRACKS_SEED
    np.testing.assert_array_equal(tasks, draw_test_set(profile.task_space, 50, STUMP_TRACKS_SEED))
    assert TaskSpace.from_dict(meta["task_space"]) == profile.task_space
    # Uniform over the box: both coordinates spread over their ranges.
    assert tasks[:, 0].max() > 2.5 and tasks[:, 1].max() > 5.0 and tasks.min() < 0.5


def test_default_walker_test_set_is_the_original_codes():
    """The original's generator: legacy np.random.seed(4222), per task height then spacing."""
    from spalp.rl.evaluator import Evaluator
    from spalp.rl.test_sets import STUMP_TRACKS_ORIGINAL_SEED, draw_original_stump_tracks

    profile = get_profile("stump-tracks")
    assert profile.test_set == profile.test_sets["original"]
    tasks, meta = load_test_set(profile.test_set)
    assert tasks.shape == (50, 2) and meta["seed"] == STUMP_TRACKS_ORIGINAL_SEED == 4222
    np.random.seed(4222)  # noqa: NPY002 - exactly as the original code does it
    expected = [[np.random.uniform(0, 3), np.random.uniform(0, 6)] for _ in range(50)]  # noqa: NPY002
    np.testing.assert_array_equal(tasks, expected)
    np.testing.assert_array_equal(tasks, draw_original_stump_tracks(50))
    cfg = resolve_config(profile.sac, {})
    assert np.array_equal(Evaluator(profile, cfg).sets["test"], tasks)
    ours = resolve_config(profile.sac, {"evaluation": {"test_set": "spalp"}})
    assert np.array_equal(Evaluator(profile, ours).sets["test"], load_test_set(
        "stump_tracks_test_set.json")[0])  # fmt: skip
    with pytest.raises(ValueError, match="named test sets: original, spalp"):
        Evaluator(profile, resolve_config(profile.sac, {"evaluation": {"test_set": "nope"}}))


def test_evaluation_log(tmp_path):
    log = EvaluationLog(tmp_path / "e.csv", 3)
    for step in (10, 20, 30):
        log.append(step, EvaluationResult(np.array([1.0, 300.0, 231.5]), np.array([0, 1, 1], bool)))
    rows = log.rows()
    assert [r["step"] for r in rows] == [10, 20, 30]
    assert rows[0]["percent_mastered"] == pytest.approx(200 / 3)
    assert rows[0]["return_02"] == 231.5
    assert log.truncate_after(15) == 2 and [r["step"] for r in log.rows()] == [10]
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left behind
    with pytest.raises(ValueError, match="expected 6 columns"):
        EvaluationLog(tmp_path / "e.csv", 4)
    with pytest.raises(ValueError, match="returns"):
        log.append(40, EvaluationResult(np.zeros(2), np.zeros(2, bool)))


def test_evaluate_tasks_on_the_probe():
    tasks = np.array([[0.1, 0.2], [0.9, 0.9], [0.5, 0.6]])
    # Reference: each episode alone, reset with seed 7 + i.
    expected = []
    for i, task in enumerate(tasks):
        env = EchoTaskEnv(SPACE, 1, 6)
        env.reset(seed=7 + i, options={"task": task})
        total, done = 0.0, False
        while not done:
            _, reward, done, _, _ = env.step(np.zeros(1, np.float32))
            total += reward
        expected.append(total)

    def predict(obs):
        assert obs.ndim == 2 and obs.shape[1] == 3  # a batch of observations
        return np.zeros((len(obs), 1), np.float32)

    for batch in (1, 2, 50):  # lockstep batches give the same episodes
        result = evaluate_tasks(
            predict, lambda: EchoTaskEnv(SPACE, 1, 6), tasks, threshold=5.0, seed=7, batch=batch
        )
        np.testing.assert_array_equal(result.returns, expected)
        assert result.mastered.tolist() == [r > 5.0 for r in expected]
    assert result.percent_mastered == pytest.approx(100 * np.mean(np.array(expected) > 5.0))
    with pytest.raises(ValueError, match="batch"):
        evaluate_tasks(predict, lambda: EchoTaskEnv(SPACE), tasks, threshold=5.0, batch=0)


# ---------------------------------------------------------------------- callbacks
def test_callbacks_log_metrics_and_save_checkpoints(tmp_path):
    teacher = make("alp-gmm", SPACE, seed=0, fit_rate=5, reward_range=(0, 20))
    venv = make_curriculum_vec_env(lambda: EchoTaskEnv(SPACE, 2, 6), teacher, 2, seed=0)
    model = SAC(
        "MlpPolicy", venv, learning_starts=10**6, buffer_size=1000, seed=0, device="cpu",
        policy_kwargs={"net_arch": [8]},
    )
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    log = EvaluationLog(tmp_path / "eval.csv", 2)
    tasks = np.array([[0.2, 0.2], [0.8, 0.8]])

    def evaluate(m):
        return evaluate_tasks(
            lambda o: m.predict(o, deterministic=True)[0], lambda: EchoTaskEnv(SPACE, 2, 2), tasks,
            threshold=4.0,
        )

    ckpt = CurriculumCheckpointCallback(tmp_path / "ckpt", teacher, venv, keep_models=1)
    evaluation = TestSetEvalCallback(evaluate, 100, log, callback_after_eval=ckpt)
    periodic = CurriculumCheckpointCallback(tmp_path / "every", teacher, save_freq=150)
    bar = TrainingProgressCallback(300, 0, evaluation, teacher)
    callbacks = [TeacherLoggerCallback(teacher, venv), evaluation, periodic, bar]
    model.learn(300, callback=CallbackList(callbacks), log_interval=1)
    venv.close()
    assert bar.bar.n == 300 and "mastered" in str(bar.bar.postfix)
    assert sorted(p.name for p in (tmp_path / "every").glob("teacher_*.npz")) == [
        "teacher_150.npz", "teacher_300.npz"
    ]
    assert latest_checkpoint(tmp_path / "every")["curriculum"] is None

    header = (tmp_path / "log" / "progress.csv").read_text().splitlines()[0].split(",")
    for key in ("teacher/n_episodes", "teacher/mean_alp", "teacher/k", "curriculum/episodes",
                "curriculum/last_task/x0", "eval/percent_mastered"):
        assert key in header
    assert [r["step"] for r in log.rows()] == [100, 200, 300]
    names = sorted(p.name for p in (tmp_path / "ckpt").iterdir())
    assert "model_300.zip" in names and "model_100.zip" not in names  # keep_models=1
    for step in (100, 200, 300):
        assert f"teacher_{step}.npz" in names and f"state_{step}.json" in names
    state = latest_checkpoint(tmp_path / "ckpt")
    assert state["step"] == 300
    restored = Teacher.load(state["teacher"])
    assert restored.n_episodes_ == teacher.n_episodes_ == state["teacher_episodes"]
    np.testing.assert_array_equal(restored.sample(), teacher.sample())
    assert len(state["curriculum"]["current"]) == 2


# ---------------------------------------------------------------------- training command
@pytest.fixture
def tiny_config(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def test_train_resume_and_evaluate_through_the_cli(tmp_path, tiny_config, capsys):
    pytest.importorskip("Box2D")
    out = tmp_path / "run"
    base = ["train", "stump-tracks", "--teacher", "spalp", "--reward-bound", "-0.1",
            "--eval-every", "500", "--n-envs", "2", "--seed", "0", "--out", str(out),
            "--config", str(tiny_config), "--no-progress"]
    assert rl_cli(*base, "--steps", "1500") == 0
    run = json.loads((out / "run.json").read_text())
    assert run["teacher_options"]["reward_bound"] == -0.1
    assert run["teacher_options"]["reward_range"] == [-150.0, 350.0]
    assert run["resolved_config"]["sac"]["gradient_steps"] == "auto"
    assert list((out / "tb").glob("events.out.tfevents.*"))
    log = EvaluationLog(out / "evaluation.csv", 2)
    assert [r["step"] for r in log.rows()] == [500, 1000, 1500]
    ckpt = out / "checkpoints"
    assert {"model_1500.zip", "teacher_1500.npz", "state_1500.json"} <= {
        p.name for p in ckpt.iterdir()
    }

    # Simulate a run killed after its 1000-step checkpoint and its 1500-step evaluation row.
    for name in ("model_1500.zip", "teacher_1500.npz", "state_1500.json"):
        (ckpt / name).unlink()
    (ckpt / "latest.json").write_text(json.dumps({"step": 1000, "state": "state_1000.json"}))
    saved = Teacher.load(ckpt / "teacher_1000.npz")
    # Resume in worker processes this time: the vec env kind may change between sessions.
    assert rl_cli(*base, "--steps", "2000", "--resume", "--vec-env", "subproc") == 0
    assert [r["step"] for r in log.rows()] == [500, 1000, 1500, 2000]  # 1500 redone, once
    final = Teacher.load(ckpt / "teacher_2000.npz")
    assert final.n_episodes_ > saved.n_episodes_
    np.testing.assert_array_equal(  # the resumed teacher grew from the saved one's history
        final.history_.tasks[: saved.history_.n], saved.history_.tasks[: saved.history_.n]
    )
    events = sorted((out / "tb").glob("events.out.tfevents.*"))
    assert len(events) == 2  # one per session
    ea_mod = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")
    for path in events:
        acc = ea_mod.EventAccumulator(str(path))
        acc.Reload()
        tags = set(acc.Tags()["scalars"])
        assert {"teacher/alpha", "teacher/n_episodes", "eval/percent_mastered"} <= tags

    capsys.readouterr()
    assert rl_cli("evaluate", str(out)) == 0
    assert "% mastered (" in capsys.readouterr().out
    assert [r["step"] for r in EvaluationLog(out / "reevaluation.csv", 2).rows()] == [2000]


@pytest.mark.parametrize(
    "extra,match",
    [
        (["--teacher", "poet"], "unknown teacher 'poet'"),
        (["--teacher", "random", "--reward-bound", "-0.1"], "spalp teacher only"),
        (["--teacher", "spalp", "--reward-bound", "0.5"], "must be a number in (-1, 0)"),
        (["--teacher", "random", "--n-envs", "0"], "n_envs must be a positive integer"),
        (["--teacher", "random", "--resume"], "cannot resume"),
    ],
)
def test_train_bad_input(tmp_path, tiny_config, capsys, extra, match):
    argv = ["train", "stump-tracks", "--steps", "100", "--eval-every", "50",
            "--out", str(tmp_path / "r"), "--config", str(tiny_config), "--no-progress", *extra]
    assert rl_cli(*argv) == 2
    assert match in capsys.readouterr().err


def test_train_refuses_unknown_env_key_and_existing_run(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[sac]\nlearning_rat = 0.1\n")
    argv = ["train", "stump-tracks", "--teacher", "random", "--steps", "10", "--eval-every", "5",
            "--out", str(tmp_path / "r"), "--no-progress"]
    assert rl_cli(*argv, "--config", str(cfg)) == 2
    assert "unknown key 'learning_rat'" in capsys.readouterr().err
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "run.json").write_text("{}")
    assert rl_cli(*argv) == 2
    assert "already holds a run" in capsys.readouterr().err
    argv[1] = "walker"
    assert rl_cli(*argv) == 2
    assert "unknown environment 'walker'" in capsys.readouterr().err
    assert rl_cli("evaluate", str(tmp_path / "nothing")) == 2


def test_teacher_options_layering():
    from spalp.rl.teachers import teacher_options

    profile = get_profile("stump-tracks")
    cfg = resolve_config(profile.sac, {"teacher": {"fit_rate": 50, "alp-gmm": {"fit_rate": 70}}})
    spalp_opts = teacher_options(profile, "spalp", None, cfg)
    assert spalp_opts["reward_bound"] == -0.1  # the profile's (paper's) walker setting
    assert spalp_opts["fit_rate"] == 50 and spalp_opts["reward_range"] == (-150.0, 350.0)
    assert teacher_options(profile, "spalp", -0.3, cfg)["reward_bound"] == -0.3
    assert teacher_options(profile, "alp-gmm", None, cfg)["fit_rate"] == 70
    random_cfg = resolve_config(profile.sac, {"teacher": {"alp-gmm": {"fit_rate": 70}}})
    assert teacher_options(profile, "random", None, random_cfg) == {}
    bad = resolve_config(profile.sac, {"teacher": {"poet": {"x": 1}}})
    with pytest.raises(ValueError, match=r"\[teacher.poet\] names no teacher"):
        teacher_options(profile, "random", None, bad)


def test_teacher_table_named_by_an_alias():
    from spalp.rl.teachers import teacher_options

    profile = get_profile("stump-tracks")
    cfg = resolve_config(profile.sac, {"teacher": {"ALP_GMM": {"fit_rate": 70}}})
    assert teacher_options(profile, "alpgmm", None, cfg)["fit_rate"] == 70
    both = resolve_config(profile.sac, {"teacher": {"alpgmm": {"fit_rate": 70},
                                                    "alp-gmm": {"fit_rate": 80}}})  # fmt: skip
    with pytest.raises(ValueError, match=r"\[teacher.alpgmm\] and \[teacher.alp-gmm\] both name"):
        teacher_options(profile, "random", None, both)


def test_teacher_sections_of_another_teacher_are_refused_not_an_alias():
    from spalp.rl.config import check_teacher_sections

    check_teacher_sections({"teacher": {"goalgan": {"noise_level": 0.1}}}, "goal-gan", where="c")
    check_teacher_sections({"teacher": {"fit_rate": 5}}, "riac", where="c")
    with pytest.raises(ValueError, match=r"c: \[teacher.alpgmm\] sets options of the alpgmm "
                                         r"teacher, but this run trains goal-gan"):
        check_teacher_sections({"teacher": {"alpgmm": {"fit_rate": 5}}}, "goalgan", where="c")
    with pytest.raises(ValueError, match=r"\[teacher.poet\] sets options"):
        check_teacher_sections({"teacher": {"poet": {}}}, "random", where="c")


def test_bad_teacher_option_leaves_no_run(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[teacher.alp-gmm]\nfit_rat = 3\n")
    out = tmp_path / "r"
    argv = ["train", "stump-tracks", "--teacher", "alp-gmm", "--steps", "10", "--eval-every", "5",
            "--out", str(out), "--config", str(cfg), "--no-progress"]
    assert rl_cli(*argv) == 2
    assert "fit_rat" in capsys.readouterr().err
    assert not out.exists()


def test_a_run_directory_in_use_is_refused_and_left_alone(tmp_path, tiny_config, capsys):
    """A second training (fresh or --resume) of a locked run directory fails at once."""
    from spalp._lock import directory_lock
    from spalp.rl.train import RunLockedError, train

    out = tmp_path / "r"
    out.mkdir()
    with directory_lock(out, "training run directory", "test", by="training"):  # a running one
        for resume in (False, True):
            if resume:
                (out / "run.json").write_text("{}")
            with pytest.raises(RunLockedError, match=f"another training \\(pid {os.getpid()}"):
                train("stump-tracks", "alp-gmm", steps=10, eval_every=5, out=out, resume=resume,
                      config=tiny_config, progress=False)  # fmt: skip
        argv = ["train", "stump-tracks", "--teacher", "alp-gmm", "--steps", "10", "--eval-every",
                "5", "--out", str(out), "--config", str(tiny_config), "--no-progress"]
        assert rl_cli(*argv, "--resume") == 2
        assert "in use by another training" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == [".lock", "run.json"]


def test_resume_with_fewer_steps_than_the_checkpoint_is_refused(tmp_path, tiny_config, capsys):
    pytest.importorskip("Box2D")
    out = tmp_path / "run"
    base = ["train", "stump-tracks", "--teacher", "alp-gmm", "--eval-every", "500", "--out",
            str(out), "--config", str(tiny_config), "--no-progress"]  # fmt: skip
    assert rl_cli(*base, "--steps", "1000") == 0
    capsys.readouterr()
    assert rl_cli(*base, "--steps", "600", "--resume") == 2
    assert "below the newest checkpoint" in capsys.readouterr().err
    assert rl_cli(*base, "--steps", "1000", "--resume") == 0  # already there: nothing to do


def test_checkpoints_keep_vec_normalize_statistics(tmp_path):
    """With a VecNormalize in the stack, each checkpoint saves its statistics (newest kept)."""
    from stable_baselines3.common.vec_env import VecNormalize

    teacher = make("alp-gmm", SPACE, seed=0, fit_rate=5, reward_range=(0, 20))
    venv = make_curriculum_vec_env(lambda: EchoTaskEnv(SPACE, 2, 6), teacher, 2, seed=0)
    normalized = VecNormalize(venv, norm_obs=True, norm_reward=True)
    model = SAC("MlpPolicy", normalized, learning_starts=10**6, buffer_size=500, seed=0,
                device="cpu", policy_kwargs={"net_arch": [8]})  # fmt: skip
    ckpt = CurriculumCheckpointCallback(tmp_path / "ckpt", teacher, venv, save_freq=100)
    model.learn(200, callback=ckpt)
    state = latest_checkpoint(tmp_path / "ckpt")
    assert state["vecnormalize"].endswith("vecnormalize_200.pkl")
    assert sorted(p.name for p in (tmp_path / "ckpt").glob("vecnormalize_*")) == [
        "vecnormalize_200.pkl"
    ]
    restored = VecNormalize.load(state["vecnormalize"], venv)
    np.testing.assert_array_equal(restored.obs_rms.mean, normalized.obs_rms.mean)
    assert restored.obs_rms.count == normalized.obs_rms.count > 0
    normalized.close()
