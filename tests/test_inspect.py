"""Inspecting a curriculum from one's own loop: fit records, the history in task units, figures
of a live teacher or of its state file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from _helpers import assert_png
from spalp import TaskSpace
from spalp.records import read_teacher
from spalp.teachers import FitLogRow, FitRecord, TaskHistory, load, make

SPACE = TaskSpace([0.0, -1.0], [10.0, 1.0], names=("gap", "tilt"))


def _run(name: str, episodes: int = 230, space: TaskSpace = SPACE, **options):
    teacher = make(name, space, seed=0, **options)
    rng = np.random.default_rng(1)
    for _ in range(episodes):
        task = teacher.sample()
        teacher.update(task, float(rng.random()))
    return teacher


@pytest.mark.parametrize(
    "name,options",
    [
        ("alp-gmm", {"fit_rate": 50}),
        ("alp-gmm", {"fit_rate": 50, "normalize_tasks": False}),
        ("spalp", {"fit_rate": 50, "reward_range": (0.0, 1.0), "reward_bound": -0.3}),
    ],
)
def test_fits_are_fit_records_readable_as_their_log_rows(name, options, tmp_path):
    teacher = _run(name, **options)
    published: list[FitRecord] = []
    teacher.add_fit_listener(published.append)
    teacher.update(teacher.sample(), 0.5)  # not a fit episode
    assert [f.episode for f in teacher.fits_] == [50, 100, 150, 200]
    last = teacher.fits_[-1]
    assert isinstance(last, FitRecord) and not last.restored
    assert last["k"] == last.k and last.get("episode") == 200.0 and "mean_alp" in last
    assert dict(last) == dict(last.log) and last == dict(last.log)
    assert last.tasks.shape == (50, 2) and last.has_mixture
    for _ in range(50):
        teacher.update(teacher.sample(), 0.5)
    assert published == [teacher.fits_[-1]] and published[0] is teacher.fits_[-1]
    # A loaded teacher: the same log; the last fit's window and mixture rebuilt exactly.
    loaded = load(teacher.save(tmp_path / "state.npz"))
    assert loaded.fits_ == teacher.fits_
    assert all(f.restored for f in loaded.fits_)
    assert all(f.tasks.shape == (0, 2) and not f.has_mixture for f in loaded.fits_[:-1])
    a, b = teacher.fits_[-1], loaded.fits_[-1]
    for field in ("tasks", "alps", "weights", "means", "covariances"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert (a.alpha, a.regularized, a.reward_bound) == (b.alpha, b.regularized, b.reward_bound)


def test_restored_spalp_records_carry_alpha_and_bound(tmp_path):
    teacher = _run("spalp", fit_rate=50, reward_range=(0.0, 1.0), reward_bound=-0.3)
    loaded = load(teacher.save(tmp_path / "state.npz"))
    for a, b in zip(teacher.fits_, loaded.fits_, strict=True):
        assert a.alpha == b.alpha or (math.isinf(a.alpha) and math.isinf(b.alpha))
        assert (a.regularized, a.reward_bound) == (b.regularized, b.reward_bound)


def test_baseline_fit_rows_read_as_attributes():
    teacher = _run("covar-gmm", episodes=400, fit_rate=100)
    row = teacher.fits_[-1]
    assert isinstance(row, FitLogRow) and row.episode == row["episode"]
    with pytest.raises(AttributeError, match="no field 'nope'"):
        _ = row.nope


def test_history_is_in_task_units(tmp_path):
    teacher = _run("alp-gmm", fit_rate=50)
    history = teacher.history()
    assert isinstance(history, TaskHistory) and len(history) == 230
    np.testing.assert_allclose(history.unit_tasks, teacher.history_.tasks)
    np.testing.assert_allclose(history.tasks, SPACE.from_unit(history.unit_tasks))
    assert history.tasks[:, 0].max() > 1.0 and history.tasks[:, 1].min() < 0.0
    np.testing.assert_array_equal(history.alps, np.abs(history.rewards - history.nn_rewards))
    raw = _run("alp-gmm", fit_rate=50, normalize_tasks=False)
    np.testing.assert_allclose(raw.history().tasks, raw.history_.tasks)
    loaded = load(teacher.save(tmp_path / "state.npz"))
    np.testing.assert_array_equal(loaded.history().tasks, history.tasks)


def test_teacher_record_reads_like_a_run(tmp_path):
    teacher = _run("spalp", fit_rate=50, reward_range=(0.0, 1.0), reward_bound=-0.3)
    record = read_teacher(teacher)
    fits = record.fits()
    assert fits["episode"].tolist() == [50.0, 100.0, 150.0, 200.0]
    assert fits["reward_bound"].tolist() == [-0.3] * 4 and "alpha" in fits
    assert [s.episode for s in record.mixtures().snapshots] == [50, 100, 150, 200]
    from_file = read_teacher(teacher.save(tmp_path / "state.npz"))
    assert [s.episode for s in from_file.mixtures().snapshots] == [200]
    assert from_file.title == "spalp | 230 episodes | state.npz"
    with pytest.raises(ValueError, match="not a teacher state file"):
        read_teacher(tmp_path / "missing.npz")


@pytest.mark.parametrize("source", ["teacher", "state"])
def test_figures_of_a_teacher_or_its_state_file(source, tmp_path):
    from spalp.plots import plot_alpha, plot_mixtures, plot_task_density

    teacher = _run("spalp", fit_rate=50, reward_range=(0.0, 1.0), reward_bound=-0.3)
    given = teacher if source == "teacher" else teacher.save(tmp_path / "state.npz")
    for figure in (plot_task_density, plot_mixtures, plot_alpha):
        assert_png(figure(given, tmp_path / f"{figure.__name__}.png"))
    one_d = _run("alp-gmm", episodes=120, space=TaskSpace([0.0], [3.0]), fit_rate=50)
    assert_png(plot_task_density(one_d, tmp_path / "one_d.png", bins=5))
    with pytest.raises(ValueError, match="bins must be an integer"):
        plot_task_density(teacher, tmp_path / "bad.png", bins=0)


@pytest.mark.parametrize("name", ["random", "spdl", "riac"])
def test_figures_say_why_a_teacher_without_fits_has_none(name, tmp_path):
    from spalp.plots import plot_mixtures, plot_task_density

    space = TaskSpace([0.0, 0.0], [1.0, 1.0])
    options = {"target_mean": [0.5, 0.5], "target_std": [0.1, 0.1]} if name == "spdl" else {}
    teacher = make(name, space, seed=0, **options)
    for figure in (plot_task_density, plot_mixtures):
        with pytest.raises(ValueError, match=f"the {name} teacher publishes no ALP mixture fits"):
            figure(teacher, tmp_path / "x.png")


def test_spalp_plot_takes_a_state_file(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from spalp.cli import main

    teacher = _run("spalp", fit_rate=50, reward_range=(0.0, 1.0), reward_bound=-0.3)
    state = teacher.save(tmp_path / "teacher.npz")
    assert main(["plot", str(state)]) == 0
    written = capsys.readouterr().out.split()
    assert [Path(p).name for p in written] == [
        "teacher_density.png", "teacher_mixtures.png", "teacher_alpha.png"
    ]
    for p in written:
        assert_png(Path(p))
    random = _run("random", episodes=10).save(tmp_path / "random.npz")
    assert main(["plot", str(random), "--out", str(tmp_path / "r")]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and "publishes no ALP mixture fits" in captured.err
    (tmp_path / "junk.npz").write_bytes(b"not a state")
    assert main(["plot", str(tmp_path / "junk.npz")]) == 2
    assert "spalp plot: error:" in capsys.readouterr().err
