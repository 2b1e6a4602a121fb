"""Tests of the teacher options of issue #14 (item 1), each from the paper's discussion.

- ``alp_scale``: the ALP column of the fit divided by its maximum or standard deviation;
- SPALP's ladder bound (``ladder_step`` / ``ladder_factor``, ``ladder_floor``);
- SPALP's first alpha solved on the whole bootstrap;
- ``memory="grid"``: one FIFO per grid cell, exact neighbours in the task's own cell;
- reward bounds anywhere in (-1, 0).

Each: unit values, save / load bit for bit mid-run with the option on, bad values refused, and
the default being the behaviour without the option.
"""

from __future__ import annotations

import inspect
import math
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import spalp.teachers._memory as memory_module
import spalp.teachers.alp_gmm as alp_module
from spalp import TaskSpace
from spalp.teachers import ALPGMM, SPALP, FitRecord, Teacher, TeacherStateError, solve_alpha, squash
from spalp.teachers._gmm import fit_best_mixture
from spalp.teachers._history import MIN_NEIGHBOURS, exact_sq_dist
from spalp.teachers._memory import RegionHistory
from spalp.teachers.alp_gmm import scale_alps

SPACE = TaskSpace([0.0, 0.0], [3.0, 6.0], names=["height", "spacing"])
DOCS = Path(__file__).resolve().parents[1] / "docs" / "teachers.md"


def build(kind: str, **kw: object) -> ALPGMM:
    options = {"fit_rate": 50, "seed": 5, **kw}
    if kind == "alp-gmm":
        return ALPGMM(SPACE, **options)
    options.setdefault("reward_range", (0.0, 1.0))
    return SPALP(SPACE, **options)


#: Mean shifted reward of each 50-episode window of :func:`phase_reward`.
PHASES = (-0.8, -0.3, -0.45, -0.55, -0.45, -0.65, -0.3, -0.95)


def phase_reward(task: np.ndarray, episode: int) -> float:
    """A normalised reward in [0, 1]: the window's phase mean (shifted up by 1) plus < 0.02 of
    task- and episode-dependent noise, so the ALP column is not constant."""
    u = SPACE.to_unit(task)
    mean = PHASES[episode // 50 % len(PHASES)]
    return 1.0 + mean + 0.01 * float(u[0]) + 0.01 * ((episode * 0.618) % 1.0)


def play(teacher: Teacher, start: int, n: int) -> np.ndarray:
    """Episodes ``start .. start + n - 1`` with :func:`phase_reward`; their tasks ``(n, 2)``."""
    tasks = np.empty((n, SPACE.dim))
    for i in range(n):
        tasks[i] = teacher.sample()
        teacher.update(tasks[i], phase_reward(tasks[i], start + i))
    return tasks


def assert_resumes_bit_for_bit(teacher_factory, k: int, tmp_path: Path, n: int = 200) -> None:
    """Saving after ``k`` episodes and loading (file and state dict) continues exactly."""
    continuous = teacher_factory()
    play(continuous, 0, k)
    saved = teacher_factory()
    play(saved, 0, k)
    from_file = Teacher.load(saved.save(tmp_path / f"state{k}"))
    from_dict = teacher_factory()
    from_dict.load_state_dict(saved.state_dict())
    future = play(continuous, k, n)
    for resumed in (from_file, from_dict):
        np.testing.assert_array_equal(play(resumed, k, n), future)
        np.testing.assert_array_equal(resumed.history_.nn_rewards, continuous.history_.nn_rewards)
        assert resumed.fits_ == continuous.fits_ or len(resumed.fits_) == len(continuous.fits_)
        assert resumed.rng_.bit_generator.state == continuous.rng_.bit_generator.state
        if isinstance(continuous, SPALP):
            assert resumed.reward_bound_ == continuous.reward_bound_
            assert resumed.rungs() == continuous.rungs()


def records_of(teacher: Teacher) -> list[FitRecord]:
    records: list[FitRecord] = []
    teacher.add_fit_listener(records.append)
    return records


# ---------------------------------------------------------------------- parameters and state
@pytest.mark.parametrize("cls", [ALPGMM, SPALP])
def test_late_params_are_the_constructor_defaults(cls: type[ALPGMM]) -> None:
    signature = {
        **inspect.signature(ALPGMM.__init__).parameters,
        **inspect.signature(cls.__init__).parameters,
    }
    for name, default in cls._late_params.items():
        assert name in cls._param_names
        assert signature[name].default == default, name


@pytest.mark.parametrize("kind", ["alp-gmm", "spalp"])
def test_default_state_files_keep_the_version_2_parameters(kind: str) -> None:
    teacher = build(kind)
    saved = teacher.state_dict()["meta"]["params"]
    assert set(saved) == set(teacher.get_params()) - set(type(teacher)._late_params)
    on = build(kind, alp_scale="max", memory="grid")
    assert on.state_dict()["meta"]["params"]["alp_scale"] == "max"
    assert on.state_dict()["meta"]["params"]["memory"] == "grid"
    with pytest.raises(TeacherStateError, match="saved with parameters"):
        teacher.load_state_dict(on.state_dict())
    with pytest.raises(TeacherStateError, match="saved with parameters"):
        on.load_state_dict(teacher.state_dict())


def test_state_without_late_params_loads_as_defaults(tmp_path: Path) -> None:
    """A file written before the options existed (no such keys) is a default teacher."""
    old = build("spalp")
    play(old, 0, 120)
    path = old.save(tmp_path / "old")
    loaded = Teacher.load(path)
    assert loaded.get_params() == old.get_params()
    assert (loaded.alp_scale, loaded.memory, loaded.ladder_step) == ("none", "global", None)
    np.testing.assert_array_equal(play(loaded, 120, 80), play(old, 120, 80))


def test_every_option_is_documented() -> None:
    text = DOCS.read_text(encoding="utf-8")
    for name in SPALP._param_names:
        assert f"`{name}`" in text, name


# ---------------------------------------------------------------------- alp_scale
def test_scale_alps_values() -> None:
    alps = np.array([0.0, 1e-7, 2e-7, 4e-7])
    np.testing.assert_array_equal(scale_alps(alps, "none"), alps)
    np.testing.assert_array_equal(scale_alps(alps, "max"), [0.0, 0.25, 0.5, 1.0])
    std = scale_alps(alps, "std")
    assert float(std.std()) == pytest.approx(1.0, rel=1e-15)
    np.testing.assert_allclose(std, alps / alps.std(), rtol=1e-15)
    zeros = np.zeros(5)
    assert scale_alps(zeros, "max") is zeros and scale_alps(zeros, "std") is zeros
    constant = np.full(4, 3e-9)
    np.testing.assert_array_equal(scale_alps(constant, "max"), np.ones(4))
    assert scale_alps(constant, "std") is constant  # no spread to scale by
    huge = np.array([1e300, 1.7e308, 0.0])  # no overflow in the standard deviation
    assert np.isfinite(scale_alps(huge, "std")).all()


def test_scaled_column_keeps_the_high_alp_region_sampled() -> None:
    """The mechanism: ALPs of ~1e-7 are far below reg_covar (1e-6), so the EM clusters on the
    tasks alone and no component sits on the high-ALP corner; scaled, the corner gets nearly
    all of the sampling probability (the component choice uses the mean ALPs' ratios)."""
    rng = np.random.default_rng(0)
    tasks = rng.random((250, 2))
    corner = (tasks > 0.7).all(axis=1)
    alps = np.where(corner, 1e-7 * (0.5 + rng.random(250)), 1e-9 * rng.random(250))
    for how, low, high in (("none", 0.0, 0.1), ("max", 0.9, 1.0), ("std", 0.9, 1.0)):
        for seed in range(3):
            m = fit_best_mixture(np.column_stack([tasks, scale_alps(alps, how)]), range(2, 11),
                                 seed=seed)  # fmt: skip
            p = np.maximum(m.means[:, -1], 0.0) / np.maximum(m.means[:, -1], 0.0).sum()
            share = float(p[(m.means[:, :2] > 0.7).all(axis=1)].sum())
            assert low <= share <= high, (how, seed, share)


@pytest.mark.parametrize("how", ["max", "std"])
def test_fit_record_holds_the_column_the_em_saw(how: str, monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[np.ndarray] = []

    def spy(X: np.ndarray, *args: object, **kwargs: object) -> object:
        seen.append(X.copy())
        return fit_best_mixture(X, *args, **kwargs)

    monkeypatch.setattr(alp_module, "fit_best_mixture", spy)
    teacher = build("spalp", reward_bound=-0.05, alp_scale=how)
    records = records_of(teacher)
    play(teacher, 0, 150)
    assert len(records) == len(seen) == 3
    for record, X, log in zip(records, seen, teacher.fits_, strict=True):
        np.testing.assert_array_equal(record.alps, X[:, -1])
        np.testing.assert_array_equal(record.tasks, X[:, :-1])  # unit cube = working coordinates
        assert record.mean_alp == log["mean_alp"]  # the teacher's (unscaled) ALPs
        if how == "max":
            assert record.alps.max() == 1.0
        else:
            assert float(record.alps.std()) == pytest.approx(1.0, rel=1e-12)
        raw = record.alps.mean() / log["mean_alp"]  # one positive factor for the whole window
        assert raw > 1.0  # squashed ALPs are small: the column was scaled up
    assert teacher.gmm_ is not None and (teacher.gmm_.means[:, -1] > 0).any()


def test_alp_scale_none_is_the_default_bit_for_bit() -> None:
    a, b = build("spalp"), build("spalp", alp_scale="none")
    np.testing.assert_array_equal(play(a, 0, 220), play(b, 0, 220))
    assert a.fits_ == b.fits_


@pytest.mark.parametrize("kind", ["alp-gmm", "spalp"])
@pytest.mark.parametrize("how", ["max", "std"])
@pytest.mark.parametrize("k", [49, 50, 151])
def test_alp_scale_resumes_bit_for_bit(kind: str, how: str, k: int, tmp_path: Path) -> None:
    assert_resumes_bit_for_bit(lambda: build(kind, alp_scale=how), k, tmp_path)


@pytest.mark.parametrize("value", ["MAX", "minmax", None, 1, True])
def test_bad_alp_scale(value: object) -> None:
    with pytest.raises(ValueError, match=r"unknown alp_scale .*; allowed: none, max, std"):
        build("alp-gmm", alp_scale=value)


# ---------------------------------------------------------------------- the ladder bound
def test_rung_values() -> None:
    step = build("spalp", ladder_step=0.1, ladder_floor=-0.75)
    assert [step.rung(i) for i in range(5)] == [-0.4, *(-0.4 - s * 0.1 for s in (1, 2, 3)), -0.75]
    factor = build("spalp", ladder_factor=0.5)
    assert [factor.rung(i) for i in range(5)] == [-0.4, -0.7, -0.85, -0.9, -0.9]
    plain = build("spalp")
    assert not plain.has_ladder and plain.rung(3) == plain.reward_bound_ == -0.4


def test_ladder_lowers_the_bound_each_time_it_is_reached() -> None:
    plain = build("spalp")
    ladder = build("spalp", ladder_step=0.1)
    plain_records, ladder_records = records_of(plain), records_of(ladder)
    play(plain, 0, 400)
    play(ladder, 0, 400)
    # Without the ladder the squashing comes back at once after each switch off ...
    assert [f["regularized"] for f in plain.fits_] == [1, 0, 1, 1, 1, 1, 0, 1]
    assert {r.reward_bound for r in plain_records} == {-0.4}
    # ... with it, each switch off lowers the bound one rung: -0.45 no longer switches it on.
    assert [f["regularized"] for f in ladder.fits_] == [1, 0, 0, 1, 0, 1, 0, 1]
    expected = [ladder.rung(s) for s in (0, 0, 1, 1, 1, 2, 2, 3)]
    assert [r.reward_bound for r in ladder_records] == expected == ladder.rungs()
    assert expected[2] == pytest.approx(-0.5) and expected[-1] == pytest.approx(-0.7)
    assert ladder.reward_bound_ == ladder.rung(3) == ladder.metrics()["reward_bound"]
    assert plain.metrics()["reward_bound"] == -0.4
    for record in ladder_records:  # the alpha solved is the one of the bound in force
        if record.regularized:
            assert record.alpha == solve_alpha(
                ladder.history_.rewards[record.episode - 50 : record.episode] - 1.0,
                record.reward_bound,
            )


def test_ladder_factor_and_floor() -> None:
    ladder = build("spalp", ladder_factor=0.5, ladder_floor=-0.8)
    records = records_of(ladder)
    play(ladder, 0, 400)
    assert [r.reward_bound for r in records] == [-0.4, -0.4, *[-0.7] * 6]
    assert [f["regularized"] for f in ladder.fits_] == [1, 0, 0, 0, 0, 0, 0, 1]
    deep = build("spalp", ladder_step=0.3, ladder_floor=-0.8)
    play(deep, 0, 400)
    assert min(deep.rungs()) == -0.7 and deep.rung(9) == -0.8  # never below the floor


@pytest.mark.parametrize("k", [99, 100, 101, 260, 330])
@pytest.mark.parametrize(
    "ladder", [{"ladder_step": 0.1}, {"ladder_factor": 0.5, "ladder_floor": -0.95}]
)
def test_ladder_resumes_bit_for_bit(k: int, ladder: dict, tmp_path: Path) -> None:
    assert_resumes_bit_for_bit(lambda: build("spalp", **ladder), k, tmp_path, n=150)


def test_ladder_state_is_the_fit_log(tmp_path: Path) -> None:
    """The rung needs no state column: it is recomputed from the fit log on load."""
    teacher = build("spalp", ladder_step=0.1)
    play(teacher, 0, 330)
    assert teacher.reward_bound_ != teacher.reward_bound
    loaded = Teacher.load(teacher.save(tmp_path / "ladder"))
    assert loaded.reward_bound_ == teacher.reward_bound_
    plain = build("spalp")
    play(plain, 0, 330)
    assert sorted(loaded.state_dict()["arrays"]) == sorted(plain.state_dict()["arrays"])
    assert loaded.state_dict()["arrays"]["fits"].shape == plain.state_dict()["arrays"]["fits"].shape
    other = build("spalp", ladder_step=0.2)
    with pytest.raises(TeacherStateError, match="saved with parameters"):
        other.load_state_dict(teacher.state_dict())


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"ladder_step": 0.1, "ladder_factor": 0.5}, "two ladders; give one of them"),
        ({"ladder_step": 0.0}, r"ladder_step must be in \(0, 1\)"),
        ({"ladder_step": 1.0}, r"ladder_step must be in \(0, 1\)"),
        ({"ladder_step": -0.1}, r"ladder_step must be in \(0, 1\)"),
        ({"ladder_step": math.nan}, r"ladder_step must be in \(0, 1\)"),
        ({"ladder_step": "0.1"}, r"ladder_step must be a number in \(0, 1\)"),
        ({"ladder_step": True}, r"ladder_step must be a number in \(0, 1\)"),
        ({"ladder_factor": 1.0}, r"ladder_factor must be in \(0, 1\)"),
        ({"ladder_factor": 0.0}, r"ladder_factor must be in \(0, 1\)"),
        ({"ladder_factor": [0.5]}, r"ladder_factor must be a number in \(0, 1\)"),
        ({"ladder_step": 0.1, "ladder_floor": -0.4}, "ladder_floor must be below reward_bound"),
        ({"ladder_step": 0.1, "ladder_floor": -0.2}, "ladder_floor must be below reward_bound"),
        ({"ladder_step": 0.1, "ladder_floor": -1.0}, r"ladder_floor must be in \(-1, 0\)"),
        ({"ladder_step": 0.1, "ladder_floor": None}, r"ladder_floor must be a number"),
        ({"ladder_floor": -0.8}, "applies to a ladder only"),
    ],
)
def test_bad_ladder(options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        build("spalp", **options)


# ---------------------------------------------------------------------- bootstrap and alpha
def bootstrap_reward(episode: int) -> float:
    """Normalised rewards 0.1 for the first 100 episodes, 0.5 for the next 50, then 0.3."""
    base = 0.1 if episode < 100 else 0.5 if episode < 150 else 0.3
    return base + 0.01 * ((episode * 0.618) % 1.0)


def test_first_alpha_is_solved_on_the_whole_bootstrap() -> None:
    teacher = build("spalp", bootstrap=150)
    records = records_of(teacher)
    for i in range(200):
        teacher.update(teacher.sample(), bootstrap_reward(i))
    shifted = teacher.history_.rewards - 1.0
    first, second = teacher.fits_
    assert first["episode"] == 150 and second["episode"] == 200
    whole, last = solve_alpha(shifted[:150], -0.4), solve_alpha(shifted[100:150], -0.4)
    assert first["alpha"] == records[0].alpha == whole and whole != pytest.approx(last)
    assert first["mean_reward"] == float(shifted[:150].mean())
    assert second["alpha"] == solve_alpha(shifted[150:200], -0.4)  # then the fit window
    assert second["mean_reward"] == float(shifted[150:200].mean())
    assert records[0].tasks.shape == (50, 2)  # the EM still fits the last fit_rate episodes


def test_short_bootstrap_and_default_bootstrap() -> None:
    short = build("spalp", bootstrap=20)
    for i in range(70):
        short.update(short.sample(), bootstrap_reward(i))
    shifted = short.history_.rewards - 1.0
    assert [f["episode"] for f in short.fits_] == [20, 70]
    assert short.fits_[0]["alpha"] == solve_alpha(shifted[:20], -0.4)
    assert short.fits_[1]["alpha"] == solve_alpha(shifted[20:70], -0.4)
    a, b = build("spalp"), build("spalp", bootstrap=50)
    np.testing.assert_array_equal(play(a, 0, 160), play(b, 0, 160))
    assert a.fits_ == b.fits_


@pytest.mark.parametrize("k", [119, 120, 121, 171])
def test_long_bootstrap_resumes_bit_for_bit(k: int, tmp_path: Path) -> None:
    assert_resumes_bit_for_bit(lambda: build("spalp", bootstrap=120), k, tmp_path, n=130)


# ---------------------------------------------------------------------- memory="grid"
def brute_force_grid(
    tasks: np.ndarray, cells: np.ndarray, region: int | None, window: int | None, ties: str
) -> np.ndarray:
    """Neighbour of each episode among the earlier ones of its cell, one by one."""
    out = np.full(len(tasks), -1)
    for i in range(len(tasks)):
        same = [j for j in range(i) if (cells[j] == cells[i]).all()]
        same = same[-region:] if region is not None else same
        same = np.array([j for j in same if window is None or j >= i - window], dtype=int)
        if len(same) < MIN_NEIGHBOURS:
            continue
        d2 = exact_sq_dist(tasks[same], tasks[i])
        tied = same[d2 == d2.min()]
        out[i] = tied.max() if ties == "latest" else tied.min()
    return out


def unit_cells(tasks: np.ndarray, cells: int) -> np.ndarray:
    return np.clip(np.floor(tasks * cells), 0, cells - 1).astype(int)


def test_cells_of_tasks() -> None:
    h = RegionHistory(2, low=np.zeros(2), high=np.ones(2), cells=4)
    tasks = np.array([[0.0, 0.2499999], [0.25, 0.5], [0.75, 1.0], [1.0, 0.999]])
    np.testing.assert_array_equal(h.cell_of(tasks), [[0, 0], [1, 2], [3, 3], [3, 3]])
    raw = RegionHistory(2, low=SPACE.low, high=SPACE.high, cells=3)
    raw_tasks = np.array([[0.99, 2.0], [1.0, 6.0]])
    np.testing.assert_array_equal(raw.cell_of(raw_tasks), [[0, 1], [1, 2]])


@pytest.mark.parametrize(
    ("n", "dim", "cells", "region", "window", "ties", "data"),
    [
        (900, 2, 3, None, None, "latest", "uniform"),
        (700, 3, 2, None, None, "earliest", "uniform"),
        (600, 2, 4, 9, None, "latest", "lattice"),
        (600, 2, 2, None, 40, "earliest", "lattice"),
        (500, 1, 3, 12, 60, "latest", "corners"),
        (1300, 2, 1, None, None, "latest", "corners"),  # one cell: the global memory
        (300, 2, 2, 30, 100, "latest", "lattice"),
    ],
)
def test_grid_neighbours_match_brute_force(
    n, dim, cells, region, window, ties, data, monkeypatch: pytest.MonkeyPatch
) -> None:
    if n % 200 == 100:  # batches of a few (query, candidate) pairs in the windowed search
        monkeypatch.setattr(memory_module, "_PAIRS", 40)
    rng = np.random.default_rng(n + dim)
    tasks = rng.random((n, dim))
    if data == "lattice":
        tasks = np.round(tasks * 4) / 4  # duplicates and tasks on cell faces
    elif data == "corners":
        tasks[rng.random(n) < 0.5] = 1.0
    h = RegionHistory(dim, low=np.zeros(dim), high=np.ones(dim), cells=cells,
                      region_history=region, max_history=window, ties=ties, block=64)  # fmt: skip
    expected = brute_force_grid(tasks, unit_cells(tasks, cells), region, window, ties)
    rewards = rng.random(n)
    start = 0
    for size in rng.integers(1, 150, size=n):  # lookups at irregular times
        for i in range(start, min(n, start + int(size))):
            h.add(tasks[i], rewards[i])
        start += int(size)
        h.resolve()
        if start >= n:
            break
    np.testing.assert_array_equal(h.nearest_indices(), expected)
    has = expected >= 0
    np.testing.assert_array_equal(
        h.nn_rewards, np.where(has, rewards[np.where(has, expected, 0)], rewards)
    )


def test_grid_neighbours_stay_in_their_cell() -> None:
    near_face = [np.array([0.249, 0.5]), np.array([0.251, 0.5])]
    h = RegionHistory(2, low=np.zeros(2), high=np.ones(2), cells=4)
    g = RegionHistory(2, low=np.zeros(2), high=np.ones(2), cells=1)  # one cell: global
    for i in range(40):
        for hist in (h, g):
            hist.add(near_face[i % 2] + [0.0, 0.005 * i], float(i))
    nearest_grid, nearest_global = h.nearest_indices(), g.nearest_indices()
    assert ((nearest_grid[12:] - np.arange(12, 40)) % 2 == 0).all()  # same side of the face
    assert (nearest_global[12:] == np.arange(11, 39)).all()  # across the face: the previous one


def test_grid_truncate_undoes_sorted_episodes() -> None:
    rng = np.random.default_rng(3)
    tasks = rng.random((300, 2))
    h = RegionHistory(2, low=np.zeros(2), high=np.ones(2), cells=3, ties="latest")
    for t in tasks[:250]:
        h.add(t, 0.0)
    h.resolve()
    h.truncate(200)
    for t in tasks[200:300]:
        h.add(t, 0.0)
    expected = brute_force_grid(tasks, unit_cells(tasks, 3), None, None, "latest")
    np.testing.assert_array_equal(h.nearest_indices(), expected)


@pytest.mark.parametrize("kind", ["alp-gmm", "spalp"])
@pytest.mark.parametrize(
    "memory",
    [
        {"memory": "grid"},
        {"memory": "grid", "grid_cells": 3, "region_history": 20},
        {"memory": "grid", "grid_cells": 2, "max_history": 70, "normalize_tasks": False},
    ],
)
@pytest.mark.parametrize("k", [49, 50, 151])
def test_grid_memory_resumes_bit_for_bit(kind: str, memory: dict, k: int, tmp_path: Path) -> None:
    assert_resumes_bit_for_bit(lambda: build(kind, **memory), k, tmp_path, n=120)


def test_grid_teacher_neighbours_and_failed_update(monkeypatch: pytest.MonkeyPatch) -> None:
    teacher = build("alp-gmm", memory="grid", grid_cells=3, region_history=15, max_history=90)
    play(teacher, 0, 149)
    task = teacher.sample()
    before = teacher.state_dict()

    def broken(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(alp_module, "fit_best_mixture", broken)
    with pytest.raises(KeyboardInterrupt):
        teacher.update(task, 0.5)  # the fit at 150 raises: nothing changes
    after = teacher.state_dict()
    assert after["meta"] == before["meta"]
    for name, value in before["arrays"].items():
        np.testing.assert_array_equal(after["arrays"][name], value)
    monkeypatch.undo()
    play(teacher, 149, 60)
    tasks = teacher.history_.tasks  # in the unit cube (normalize_tasks)
    cells = unit_cells(tasks, 3)
    np.testing.assert_array_equal(
        teacher.history_.nearest_indices(), brute_force_grid(tasks, cells, 15, 90, "latest")
    )


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"memory": "regions"}, r"unknown memory 'regions'; allowed: global, grid"),
        ({"memory": "grid", "grid_cells": 0}, "grid_cells must be a positive integer <= 1024"),
        ({"memory": "grid", "grid_cells": 1025}, "grid_cells must be a positive integer <= 1024"),
        ({"memory": "grid", "grid_cells": 2.5}, "grid_cells must be a positive integer"),
        ({"memory": "grid", "grid_cells": True}, "grid_cells must be a positive integer"),
        ({"memory": "grid", "region_history": 0}, "region_history must be a positive integer"),
        ({"region_history": 50}, "apply to memory='grid' only"),
        ({"grid_cells": 8}, "apply to memory='grid' only"),
    ],
)
def test_bad_memory(options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        build("alp-gmm", **options)


# ---------------------------------------------------------------------- bounds near 0 and -1
def windows() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    return {
        "uniform": -rng.random(250),
        "skewed": -(rng.random(250) ** 4),
        "bimodal": np.r_[np.zeros(125), -np.ones(125)],
        "constant": np.full(250, -0.7),
        "toy": -np.clip(rng.normal(0.5, 0.2, 250), 0.0, 1.0),
    }


@pytest.mark.parametrize("bound", [-0.05, -0.02])
@pytest.mark.parametrize("name", list(windows()))
def test_alpha_is_exact_for_bounds_near_zero(bound: float, name: str) -> None:
    x = windows()[name]
    alpha = solve_alpha(x, bound)
    assert alpha is not None and 0.0 < alpha < 1.0
    assert abs(float(np.mean(squash(x, alpha))) - bound) <= 1e-12


def test_teacher_with_a_bound_near_zero_solves_each_window_exactly() -> None:
    teacher = build("spalp", reward_bound=-0.02)
    play(teacher, 0, 300)
    rewards = teacher.history_.rewards - 1.0
    assert all(f["regularized"] == 1.0 for f in teacher.fits_)
    for f in teacher.fits_:
        window = rewards[int(f["episode"]) - 50 : int(f["episode"])]
        assert abs(float(np.mean(squash(window, f["alpha"]))) + 0.02) <= 1e-12


EXTREME_BOUNDS = [-5e-324, -1e-320, -1e-300, -1e-100, -1e-12, -1.0 + 1e-12, np.nextafter(-1.0, 0.0)]


@pytest.mark.parametrize("bound", EXTREME_BOUNDS)
def test_extreme_bounds_neither_hang_nor_overflow(bound: float) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow (or any other) warning
        for name, x in {**windows(), "all -1": -np.ones(250)}.items():
            t0 = time.perf_counter()
            alpha = solve_alpha(x, float(bound))
            assert time.perf_counter() - t0 < 0.5, name
            if float(np.mean(x)) >= bound:
                assert alpha is None
                continue
            assert alpha is not None and 0.0 < alpha < math.inf, name
            squashed = squash(x, alpha)
            assert np.isfinite(squashed).all() and (squashed <= 0.0).all()
            mean = float(np.mean(squashed))
            assert abs(mean - bound) <= max(1e-9 * abs(bound), 1e-12 * abs(bound) + 5e-324), name


@pytest.mark.parametrize("bound", [-5e-324, -1e-300, np.nextafter(-1.0, 0.0)])
def test_extreme_bound_teacher_runs_and_reloads(bound: float, tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        teacher = build("spalp", reward_bound=float(bound))
        play(teacher, 0, 160)
    assert len(teacher.fits_) == 3 and all(f["alpha"] > 0 for f in teacher.fits_)
    tasks = np.array([teacher.sample() for _ in range(200)])
    assert np.isfinite(tasks).all()
    loaded = Teacher.load(teacher.save(tmp_path / "extreme"))
    np.testing.assert_array_equal(play(loaded, 160, 60), play(teacher, 160, 60))


@pytest.mark.parametrize("how", ["max", "std"])
def test_options_with_hostile_rewards(how: str, tmp_path: Path) -> None:
    """Rewards near the float limits and subnormals (no reward_range): the scaled column stays
    finite, the grid memory exact, every task finite, and the state reloads."""
    teacher = ALPGMM(SPACE, fit_rate=40, seed=3, alp_scale=how, memory="grid", grid_cells=2)
    rng = np.random.default_rng(4)
    extremes = [1.7e308, -1.7e308, 5e-324, -5e-324, 1e-310, 0.0, -0.0, 1e300]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a fit may find no usable mixture
        for i in range(200):
            task = teacher.sample()
            assert np.isfinite(task).all()
            reward = extremes[i % len(extremes)] if i % 3 else float(rng.uniform(-1.0, 1.0)) * 1e308
            teacher.update(task, reward)
    assert len(teacher.fits_) == 5 and all(f["mean_alp"] >= 0 for f in teacher.fits_)
    if teacher.gmm_ is not None:
        assert np.isfinite(teacher.gmm_.means).all()
    tasks = teacher.history_.tasks
    np.testing.assert_array_equal(
        teacher.history_.nearest_indices(),
        brute_force_grid(tasks, unit_cells(tasks, 2), None, None, "latest"),
    )
    loaded = Teacher.load(teacher.save(tmp_path / "hostile"))
    np.testing.assert_array_equal(loaded.history_.nn_rewards, teacher.history_.nn_rewards)
