"""Figures of ``spalp train`` run directories (``spalp plot``) and the mixture snapshot callback.

The run directories are fakes written here: ``run.json``, ``evaluation.csv`` in the walker and
ball-catching layouts, and teacher checkpoints of real teachers driven by a synthetic reward.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("stable_baselines3")

from _helpers import assert_png, write_csv
from spalp import TaskSpace
from spalp.experiments import plots
from spalp.rl.callbacks import MixtureSnapshotCallback
from spalp.teachers import Teacher, make

SPACE = TaskSpace([0.0, 0.0], [3.0, 6.0], names=["stump_height", "obstacle_spacing"])
FIT_RATE = 40
STEPS_PER_EPISODE = 100  # fake env steps per episode: checkpoint step = episodes * 100


def _reward(task: np.ndarray, episode: int) -> float:
    """A return in [-150, 350]: low at first (SPALP squashes), rising with episodes, higher
    near the origin corner (easy tasks)."""
    u = SPACE.to_unit(task)
    progress = min(1.0, episode / 200.0)
    return float(-150.0 + 500.0 * progress * (1.0 - 0.3 * float(u.mean())))


def _drive(teacher: Teacher, episodes: int, *, start: int = 0,
           on_fit=None, checkpoint=None) -> None:
    """Run ``episodes`` synthetic episodes; ``on_fit(teacher)`` after each fit,
    ``checkpoint(episode)`` every 60 episodes."""
    n_fits = len(getattr(teacher, "fits_", []))
    for ep in range(start + 1, start + episodes + 1):
        task = teacher.sample()
        teacher.update(task, _reward(task, ep))
        fits = getattr(teacher, "fits_", None)
        if on_fit is not None and fits is not None and len(fits) != n_fits:
            n_fits = len(fits)
            on_fit(teacher)
        if checkpoint is not None and ep % 60 == 0:
            checkpoint(ep)


def _teacher(name: str, seed: int = 0) -> Teacher:
    options: dict[str, object] = {}
    if name != "random":
        options.update(fit_rate=FIT_RATE, k_range=(1, 3), reward_range=(-150.0, 350.0))
    if name == "spalp":
        options["reward_bound"] = -0.4
    return make(name, SPACE, seed=seed, **options)


def _write_train_run(
    run_dir: Path, teacher_name: str, *, seed: int = 0, episodes: int = 360,
    env: str = "stump-tracks", n_eval: int = 3,
) -> dict[str, list]:
    """A fake ``spalp train`` run dir; returns the ALP windows seen at each fit (the truth)."""
    ckpt = run_dir / "checkpoints"
    ckpt.mkdir(parents=True)
    teacher = _teacher(teacher_name, seed)
    options = teacher.get_params()
    run_info = {"env": env, "teacher": teacher_name, "n_envs": 2, "seed": seed,
                "reward_bound": None, "config": {},
                "teacher_options": {k: v for k, v in options.items()
                                    if k in ("reward_bound", "reward_range")},
                "steps": episodes * STEPS_PER_EPISODE, "eval_every": 6000}
    (run_dir / "run.json").write_text(json.dumps(run_info), encoding="utf-8")
    truth: dict[str, list] = {"episode": [], "X": []}

    def on_fit(t: Teacher) -> None:
        n = t.history_.n
        w = slice(max(0, n - t.fit_rate), n)
        truth["episode"].append(n)
        truth["X"].append(np.column_stack([t.history_.tasks[w], t.window_alps()]).copy())

    def checkpoint(ep: int) -> None:
        teacher.save(ckpt / f"teacher_{ep * STEPS_PER_EPISODE}.npz")

    _drive(teacher, episodes, on_fit=on_fit, checkpoint=checkpoint)
    rng = np.random.default_rng(seed + 7)
    steps = [6000 * (i + 1) for i in range(n_eval)]
    if env == "stump-tracks":
        header = ["step", "percent_mastered", *[f"return_{i:02d}" for i in range(50)]]
        rows = []
        for j, s in enumerate(steps):
            ret = rng.uniform(-150, 150 + 100 * j, 50)
            rows.append([s, 100.0 * float(np.mean(ret > 230)), *ret.tolist()])
    else:
        header = ["step", "catch_rate_target", "catch_rate_uniform", "mean_return_target",
                  "mean_return_uniform"]
        rows = [[s, 10.0 * j + rng.uniform(0, 5), 5.0 * j, -10.0 + j, -20.0 + j]
                for j, s in enumerate(steps)]
    write_csv(run_dir / "evaluation.csv", header, rows)
    return truth


@pytest.fixture(scope="module")
def walker(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, dict]]:
    root = tmp_path_factory.mktemp("walker")
    truths = {}
    for name in ("random", "alp-gmm", "spalp"):
        truths[name] = _write_train_run(root / f"{name}-s0", name)
    _write_train_run(root / "spalp-s1", "spalp", seed=1)  # a second seed of one label
    return root, truths


def test_single_walker_run_writes_every_figure(walker, tmp_path: Path) -> None:
    root, _ = walker
    msgs: list[str] = []
    written = plots.plot_dir(root / "spalp-s0", tmp_path, on_skip=msgs.append)
    names = sorted(p.name for p in written)
    assert names == ["alpha.png", "eval_curve.png", "mixtures.png", "test_tasks.png"], msgs
    for p in written:
        assert_png(p)
    assert msgs == []


def test_parent_folder_one_figure_per_kind(walker, tmp_path: Path) -> None:
    root, _ = walker
    msgs: list[str] = []
    written = {p.name for p in plots.plot_dir(root, tmp_path, on_skip=msgs.append)}
    assert {"eval_curve.png", "test_tasks.png"} <= written
    assert "mixtures_stump-tracks_alp-gmm_seed0.png" in written
    assert "alpha_stump-tracks_spalp_rb=-0.4_seed0.png" in written
    assert not any("seed1" in n for n in written)  # teacher figures: first seed per label only
    assert not any("random" in n for n in written if n.startswith("mixtures"))
    for name in written:
        assert_png(tmp_path / name)
    # The spalp label has two seeds: one line with n=2.
    runs = [plots.load_training_run(p) for p in plots.find_training_runs(root)]
    assert sorted(r.teacher_label for r in runs).count("spalp(rb=-0.4)") == 2


def test_ball_layout_curve(tmp_path: Path) -> None:
    run = tmp_path / "ball" / "alp-gmm-s0"
    _write_train_run(run, "alp-gmm", env="ball-catching", episodes=120)
    r = plots.load_training_run(run)
    assert r.metric == "rates"
    assert r.rate_columns == ["catch_rate_target", "catch_rate_uniform"]
    written = {p.name for p in plots.plot_dir(run, tmp_path / "fig", on_skip=lambda m: None)}
    assert written == {"eval_curve.png", "mixtures.png"}  # no test-task map for rates


def test_fit_window_equals_window_alps_bit_for_bit(walker) -> None:
    root, truths = walker
    for name in ("alp-gmm", "spalp"):
        final = plots.checkpoint_teachers(root / f"{name}-s0")[-1][1]
        teacher = Teacher.load(final)
        truth = truths[name]
        fit_eps = [int(f["episode"]) for f in teacher.fits_]
        assert fit_eps == truth["episode"]
        for fit, X in zip(teacher.fits_, truth["X"], strict=True):
            np.testing.assert_array_equal(plots.fit_window(teacher, fit), X)
    # The synthetic reward made SPALP squash at some fits and not at others.
    reg = [f["regularized"] for f in Teacher.load(final).fits_]
    assert 0 < sum(reg) < len(reg)


def test_mixtures_from_checkpoints_one_per_distinct_fit(walker) -> None:
    root, truths = walker
    data = plots.mixtures_from_checkpoints(root / "spalp-s0")
    # Checkpoints every 60 episodes, fits every 40: each checkpoint's last fit.
    expected = sorted({(ep // FIT_RATE) * FIT_RATE for ep in range(60, 361, 60)})
    assert data["fit_episodes"].tolist() == expected
    for i, e in enumerate(expected):
        j = truths["spalp"]["episode"].index(e)
        np.testing.assert_array_equal(data[f"fit{i}_X"], truths["spalp"]["X"][j])
    assert data["task_high"].tolist() == [3.0, 6.0]


def test_bootstrap_only_run_skips_cleanly(tmp_path: Path) -> None:
    run = tmp_path / "spalp-s0"
    _write_train_run(run, "spalp", episodes=FIT_RATE - 1)
    msgs: list[str] = []
    written = {p.name for p in plots.plot_dir(run, tmp_path / "fig", on_skip=msgs.append)}
    assert written == {"eval_curve.png", "test_tasks.png"}
    # No checkpoint (the first is at episode 60): both teacher figures say why they are skipped.
    assert any("mixtures.png skipped" in m for m in msgs)
    assert any("alpha.png skipped" in m for m in msgs)
    # With a checkpoint in the bootstrap the message names it.
    teacher = _teacher("spalp")
    _drive(teacher, 30)
    teacher.save(run / "checkpoints" / "teacher_3000.npz")
    msgs.clear()
    plots.plot_dir(run, tmp_path / "fig", on_skip=msgs.append)
    assert any("no teacher fit yet (still in the bootstrap: 30 episodes" in m for m in msgs)
    assert any("no SPALP fit yet" in m for m in msgs)


def test_run_without_evaluation_rows_is_reported(tmp_path: Path) -> None:
    run = tmp_path / "runs" / "random-s0"
    run.mkdir(parents=True)
    (run / "run.json").write_text(json.dumps({"env": "stump-tracks", "teacher": "random"}))
    msgs: list[str] = []
    assert plots.plot_dir(tmp_path / "runs", tmp_path / "fig", on_skip=msgs.append) == []
    assert any("no evaluation rows yet" in m for m in msgs)


def _fake_model(step: int) -> SimpleNamespace:
    return SimpleNamespace(num_timesteps=step)


def test_snapshot_callback_writes_every_fit(tmp_path: Path) -> None:
    teacher = _teacher("spalp")
    path = tmp_path / "run" / "mixtures.npz"
    cb = MixtureSnapshotCallback(path, teacher)
    truth: list[np.ndarray] = []

    def on_fit(t: Teacher) -> None:
        n = t.history_.n
        truth.append(np.column_stack([t.history_.tasks[n - t.fit_rate:n], t.window_alps()]))

    step = 0
    for ep in range(1, 201):
        task = teacher.sample()
        n_before = len(teacher.fits_)
        teacher.update(task, _reward(task, ep))
        if len(teacher.fits_) != n_before:
            on_fit(teacher)
        step += STEPS_PER_EPISODE
        cb.model = _fake_model(step)
        cb.on_step()
    with np.load(path) as npz:
        data = {k: npz[k] for k in npz.files}
    assert data["fit_episodes"].tolist() == [40, 80, 120, 160, 200]
    assert data["fit_steps"].tolist() == [e * STEPS_PER_EPISODE for e in (40, 80, 120, 160, 200)]
    for i, X in enumerate(truth):
        np.testing.assert_array_equal(data[f"fit{i}_X"], X)
    np.testing.assert_array_equal(data["fit4_means"], teacher.gmm_.means)
    assert not list(path.parent.glob("*.tmp"))  # the atomic write left no temporary file

    # Resume from a checkpoint taken after fit 2 (episode 120): later snapshots are dropped.
    state = tmp_path / "teacher_120.npz"
    t2 = _teacher("spalp")
    _drive(t2, 120)
    t2.save(state)
    resumed = MixtureSnapshotCallback(path, Teacher.load(state))
    assert resumed.fit_episodes == [40, 80, 120]

    # The run directory then plots from mixtures.npz (every fit) instead of the checkpoints.
    run = tmp_path / "run"
    (run / "run.json").write_text(json.dumps({"env": "stump-tracks", "teacher": "spalp"}))
    write_csv(run / "evaluation.csv", ["step"], [[1000]])
    out = plots.plot_training_mixtures(run, tmp_path / "m.png")
    assert_png(out)


def test_snapshot_callback_noop_for_random(tmp_path: Path) -> None:
    teacher = _teacher("random")
    cb = MixtureSnapshotCallback(tmp_path / "mixtures.npz", teacher)
    _drive(teacher, 50)
    cb.model = _fake_model(5000)
    assert cb.on_step() is True
    assert not (tmp_path / "mixtures.npz").exists()


def test_snapshot_callback_in_sb3_training(tmp_path: Path) -> None:
    """A real (tiny) SB3 run on the probe env: the callback sees the fits."""
    from stable_baselines3 import SAC

    from spalp.rl.probe import EchoTaskEnv
    from spalp.rl.wrappers import CurriculumWrapper

    env = EchoTaskEnv()
    teacher = make("alp-gmm", env.task_space, fit_rate=20, k_range=(1, 2), seed=0)
    wrapped = CurriculumWrapper(env, teacher)
    model = SAC("MlpPolicy", wrapped, learning_starts=10_000, seed=0, device="cpu",
                policy_kwargs={"net_arch": [8]})
    cb = MixtureSnapshotCallback(tmp_path / "mixtures.npz", teacher)
    model.learn(total_timesteps=300, callback=cb)
    assert len(teacher.fits_) >= 1
    with np.load(tmp_path / "mixtures.npz") as npz:
        assert npz["fit_episodes"].tolist() == [int(f["episode"]) for f in teacher.fits_]


def test_rl_sweep_gets_training_figures(tmp_path: Path) -> None:
    """A sweep of RL runs (``RUN_DIR/summary.json``, the training in ``RUN_DIR/train``)."""
    sweep = tmp_path / "sweep"
    run = sweep / "stump-tracks" / "alp-gmm" / "seed0"
    _write_train_run(run / "train", "alp-gmm", episodes=120)
    (sweep / "sweep.json").write_text("{}")
    (run / "summary.json").write_text(json.dumps({"final_mastered": 0.0}))
    msgs: list[str] = []
    written = {p.name for p in plots.plot_dir(sweep, tmp_path / "fig", on_skip=msgs.append)}
    assert {"eval_curve.png", "test_tasks.png", "squash.png"} <= written
    assert "mixtures_stump-tracks_alp-gmm_seed0.png" in written
