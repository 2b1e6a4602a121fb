"""Figures of RL runs (``spalp train`` directories, RL sweep runs) and the SB3 fit-log callback.

The run directories are written here through the real writers: ``run.json`` (the settings a
training writes), ``evaluation.csv`` (:class:`~spalp.rl.evaluation.EvaluationLog` /
:class:`~spalp.rl.evaluation.RateLog`) and the fit log (:class:`spalp.records.FitLog`, what
:class:`~spalp.rl.callbacks.FitLogCallback` writes) of real teachers driven by a synthetic
return. No run has a teacher checkpoint: the figures need none.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from _helpers import assert_png
from spalp import TaskSpace, plots
from spalp.experiments.runs import RunSpec
from spalp.records import SPEC, FitLog, read_fits, read_mixtures, read_run, write_json
from spalp.rl.evaluation import (
    EvaluationLog,
    EvaluationResult,
    RateLog,
    SuccessEvaluation,
    load_test_set,
)
from spalp.rl.profiles import get_profile
from spalp.teachers import FitRecord, Teacher, make

FIT_RATE = 40
STEPS_PER_EPISODE = 100  # fake env steps per episode
_WALKER = get_profile("stump-tracks")
#: The walker's test tasks, as the caller of the plots passes them (the records lack them).
TEST_TASKS = {
    "stump-tracks": plots.MasteryTasks(
        load_test_set(_WALKER.test_set)[0], _WALKER.task_space.names, _WALKER.mastery_threshold
    )
}


def _return(space: TaskSpace, task: np.ndarray, episode: int) -> float:
    """A return in [-150, 350]: low at first (SPALP squashes), rising with the episodes, higher
    near the low corner of the task space (easy tasks)."""
    progress = min(1.0, episode / 200.0)
    return float(-150.0 + 500.0 * progress * (1.0 - 0.3 * float(space.to_unit(task).mean())))


def _teacher(name: str, space: TaskSpace, seed: int) -> Teacher:
    options: dict[str, object] = {}
    if name != "random":
        options.update(fit_rate=FIT_RATE, k_range=(1, 3), reward_range=(-150.0, 350.0))
    if name == "spalp":
        options["reward_bound"] = -0.4
    return make(name, space, seed=seed, **options)


def _fit_log(run_dir: Path, teacher: Teacher, episodes: int) -> None:
    """Drive ``teacher`` for ``episodes`` episodes and write its fit log as the callback does
    (a ``step`` column; an empty log for a teacher that never fits)."""
    log = FitLog(run_dir, teacher.task_space)

    def on_fit(record: FitRecord) -> None:
        log(record)
        log.rows[-1]["step"] = float(record.episode * STEPS_PER_EPISODE)

    teacher.add_fit_listener(on_fit)
    for ep in range(1, episodes + 1):
        task = teacher.sample()
        teacher.update(task, _return(teacher.task_space, task, ep))
    log.flush()


def _evaluations(run_dir: Path, env: str, n_eval: int, seed: int) -> None:
    rng = np.random.default_rng(seed + 7)
    steps = [6000 * (i + 1) for i in range(n_eval)]
    if env == "stump-tracks":
        log = EvaluationLog(run_dir / "evaluation.csv", 50)
        for j, s in enumerate(steps):
            returns = rng.uniform(-150, 150 + 100 * j, 50)
            log.append(s, EvaluationResult(returns, returns > 230.0))
        return
    log = RateLog(run_dir / "evaluation.csv", ["target", "uniform"], prefix="catch_rate")
    for j, s in enumerate(steps):
        results = {
            k: EvaluationResult(r, np.zeros(20, bool), successes=rng.random(20) < 0.1 * (j + i))
            for i, (k, r) in enumerate((k, rng.uniform(-35, 95, 20)) for k in ("target", "uniform"))
        }
        log.append(s, SuccessEvaluation(results, prefix="catch_rate"))


def _train_run(
    run_dir: Path,
    name: str,
    *,
    seed: int = 0,
    episodes: int = 360,
    env: str = "stump-tracks",
    n_eval: int = 3,
) -> Path:
    """A ``spalp train`` run directory (settings, evaluations, fit log) of teacher ``name``."""
    run_dir.mkdir(parents=True)
    profile = get_profile(env)
    teacher = _teacher(name, profile.task_space, seed)
    options = {k: v for k, v in teacher.get_params().items() if k in ("reward_bound",)}
    write_json(
        run_dir / "run.json",
        {
            "env": env,
            "teacher": name,
            "n_envs": 1,
            "seed": seed,
            "reward_bound": None,
            "config": {},
            "env_id": profile.env_id,
            "teacher_options": options,
            "steps": episodes * STEPS_PER_EPISODE,
            "eval_every": 6000,
            "resolved_config": {"evaluation": {"threshold": 230.0, "n_tasks": None}},
        },
    )
    _evaluations(run_dir, env, n_eval, seed)
    _fit_log(run_dir, teacher, episodes)
    return run_dir


@pytest.fixture(scope="module")
def walker(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("walker")
    for name in ("random", "alp-gmm", "spalp"):
        _train_run(root / f"{name}-s0", name)
    _train_run(root / "spalp-s1", "spalp", seed=1)  # a second seed of one label
    return root


def test_single_walker_run_writes_every_figure(walker: Path, tmp_path: Path) -> None:
    msgs: list[str] = []
    written = plots.plot_dir(
        walker / "spalp-s0", tmp_path, on_skip=msgs.append, test_tasks=TEST_TASKS
    )
    names = sorted(p.name for p in written)
    assert names == ["alpha.png", "eval_curve.png", "mixtures.png", "test_tasks.png"], msgs
    for p in written:
        assert_png(p)
    assert msgs == []


def test_figure_functions_take_records_and_paths(walker: Path, tmp_path: Path) -> None:
    runs = [read_run(walker / "spalp-s0"), walker / "spalp-s1", walker / "alp-gmm-s0"]
    assert_png(plots.plot_eval_curve(runs, tmp_path / "e.png"))
    assert_png(plots.plot_curves(runs, tmp_path / "c.png"))  # the headline column over steps
    assert_png(plots.plot_test_tasks(runs, tmp_path / "t.png", TEST_TASKS["stump-tracks"]))
    assert_png(plots.plot_alpha(runs[0], tmp_path / "a.png"))
    assert_png(plots.plot_mixtures(runs[1], tmp_path / "m.png", plots.PAPER_MIXTURE_EPISODES))


def test_parent_folder_one_figure_per_kind(walker: Path, tmp_path: Path) -> None:
    msgs: list[str] = []
    written = {
        p.name for p in plots.plot_dir(walker, tmp_path, on_skip=msgs.append, test_tasks=TEST_TASKS)
    }
    assert written == {
        "eval_curve.png",
        "test_tasks.png",
        "mixtures_stump-tracks_alp-gmm_seed0.png",
        "mixtures_stump-tracks_spalp_rb=-0.4_seed0.png",
        "alpha_stump-tracks_spalp_rb=-0.4_seed0.png",
    }
    for name in written:
        assert_png(tmp_path / name)
    # The random teacher's (empty) fit log: skipped with a message.
    assert msgs == [
        "mixtures_stump-tracks_random_seed0.png skipped: stump-tracks | random | seed 0: no fit "
        "log (the random teacher publishes no ALP mixture fits)"
    ]
    assert read_fits(walker / "random-s0")["episode"].size == 0


def test_ball_catching_rates_and_three_task_dimensions(tmp_path: Path) -> None:
    run = _train_run(tmp_path / "ball" / "spalp-s0", "spalp", env="ball-catching", episodes=120)
    assert read_mixtures(run).task_space.names == ("phi", "r", "d")
    written = {p.name for p in plots.plot_dir(run, tmp_path / "fig", on_skip=pytest.fail)}
    assert written == {"eval_curve.png", "mixtures.png", "alpha.png"}  # no test-task map
    for name in written:
        assert_png(tmp_path / "fig" / name)
    with pytest.raises(ValueError, match="% mastered"):
        plots.plot_test_tasks([run], tmp_path / "t.png", TEST_TASKS["stump-tracks"])


def test_bootstrap_only_run_skips_cleanly(tmp_path: Path) -> None:
    run = _train_run(tmp_path / "spalp-s0", "spalp", episodes=FIT_RATE - 1)
    msgs: list[str] = []
    written = plots.plot_dir(run, tmp_path / "fig", on_skip=msgs.append, test_tasks=TEST_TASKS)
    assert {p.name for p in written} == {"eval_curve.png", "test_tasks.png"}
    for name in ("mixtures.png", "alpha.png"):
        assert any(m.startswith(f"{name} skipped") and "in its bootstrap" in m for m in msgs), msgs


def test_runs_without_evaluation_rows_are_reported(tmp_path: Path) -> None:
    root = tmp_path / "runs"
    _train_run(root / "random-s0", "random", n_eval=0, episodes=10)
    spalp = _train_run(root / "spalp-s0", "spalp", n_eval=0)
    (spalp / "evaluation.csv").write_text("step,percent_mastered\n", encoding="utf-8")
    msgs: list[str] = []
    written = {
        p.name
        for p in plots.plot_dir(root, tmp_path / "fig", on_skip=msgs.append, test_tasks=TEST_TASKS)
    }
    # The teacher figures come from the fit log, whatever the evaluations.
    assert written == {
        "mixtures_stump-tracks_spalp_rb=-0.4_seed0.png",
        "alpha_stump-tracks_spalp_rb=-0.4_seed0.png",
    }
    assert sum("no evaluation rows yet" in m for m in msgs) == 2
    assert any(m.startswith("eval_curve.png skipped") for m in msgs)
    with pytest.raises(ValueError, match=r"no run has evaluation\.csv rows yet"):
        plots.plot_eval_curve([spalp], tmp_path / "e.png")


def test_rl_sweep_gets_training_figures(tmp_path: Path) -> None:
    """A sweep of RL runs (``RUN_DIR/config.json``, the training in ``RUN_DIR/train``)."""
    sweep = tmp_path / "sweep"
    spec = RunSpec(
        kind="stump-tracks",
        env={},
        teacher={"name": "alp-gmm", "options": {}},
        seed=0,
        episodes=12000,
        labels={"env": "walker", "teacher": "alp-gmm"},
    )
    run = sweep / "runs" / spec.relpath
    _train_run(run / "train", "alp-gmm", episodes=120)
    write_json(run / SPEC, spec.to_dict())
    write_json(sweep / "sweep.json", {"runs": [str(spec.relpath)]})
    written = plots.plot_dir(sweep, tmp_path / "fig", on_skip=pytest.fail, test_tasks=TEST_TASKS)
    written = {p.name for p in written}
    assert written == {"eval_curve.png", "test_tasks.png", "mixtures_walker_alp-gmm_seed0.png"}
    assert_png(tmp_path / "fig" / "test_tasks.png")


def test_fit_log_callback_in_sb3_training(tmp_path: Path) -> None:
    """A real (tiny) SB3 run on the probe env: one fits.csv row and one mixtures.npz snapshot
    per fit the teacher made, which the figures then draw."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import SAC

    from spalp.rl.callbacks import FitLogCallback
    from spalp.rl.probe import EchoTaskEnv
    from spalp.rl.wrappers import CurriculumWrapper

    space = TaskSpace([0.0, 0.0], [2.0, 1.0], names=("width", "height"))
    env = EchoTaskEnv(space)
    teacher = make("spalp", space, fit_rate=20, k_range=(1, 2), reward_range=(0.0, 20.0), seed=0)
    seen: list[FitRecord] = []
    teacher.add_fit_listener(seen.append)
    model = SAC(
        "MlpPolicy",
        CurriculumWrapper(env, teacher),
        learning_starts=10_000,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [8]},
    )
    run = tmp_path / "run"
    model.learn(total_timesteps=300, callback=FitLogCallback(run, teacher))
    assert len(seen) >= 2
    fits, mixtures = read_fits(run), read_mixtures(run)
    assert fits["episode"].tolist() == [r.episode for r in seen]
    assert mixtures.episodes.tolist() == [r.episode for r in seen]
    assert np.all(np.diff(fits["step"]) > 0) and fits["step"][-1] <= 300
    for snap, record in zip(mixtures.snapshots, seen, strict=True):
        np.testing.assert_array_equal(snap.X, record.window)
    assert mixtures.task_space == space
    write_json(
        run / "run.json",
        {"env": "probe", "teacher": "spalp", "seed": 0, "teacher_options": {"reward_bound": -0.4}},
    )
    assert_png(plots.plot_mixtures(run, tmp_path / "m.png"))
    assert_png(plots.plot_alpha(run, tmp_path / "a.png"))


def test_test_task_map_needs_the_tasks(walker: Path, tmp_path: Path) -> None:
    """Without the test tasks' coordinates the map is skipped, saying why; with them, the
    mastered tasks are those the run's evaluation counted (its top returns)."""
    msgs: list[str] = []
    written = plots.plot_dir(walker / "alp-gmm-s0", tmp_path, on_skip=msgs.append)
    assert {p.name for p in written} == {"eval_curve.png", "mixtures.png"}
    assert msgs == [
        "test_tasks.png skipped: the stump-tracks runs hold no test_set.json (written by spalp "
        "train since records format 1); pass the test tasks to plot_dir as test_tasks"
    ]
    with pytest.raises(ValueError, match="2 names"):
        plots.MasteryTasks(np.zeros((3, 2)), ["a"])
    from spalp.plots.tasks import _panel

    panel = _panel(read_run(walker / "alp-gmm-s0"), TEST_TASKS["stump-tracks"])
    np.testing.assert_array_equal(panel.mastered, panel.returns > 230.0)
    assert panel.threshold == 230.0 and panel.step == 18000
