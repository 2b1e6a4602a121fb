"""Tests of the RIAC baseline: ALP by hand, splits, sampling modes, determinism, bit-exact state
round trips, state validation, hostile rewards and the toy command (with Covar-GMM)."""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import spalp.teachers.riac as riac_module
from _helpers import assert_edit_refused, assert_same_state, flip_member_bit, members
from _helpers import edit_array as _arr
from _helpers import edit_scalar as _scalar
from _helpers import put_value as _put
from spalp import TaskSpace
from spalp.cli import main
from spalp.records import TEACHER_STATE
from spalp.teachers import RIAC, Teacher, TeacherStateError, get_class, make

SPACE = TaskSpace([0.0, -1.0], [2.0, 3.0], names=["height", "gap"])
SMALL = {"max_region_size": 20, "n_split_attempts": 10}
Reward = Callable[[np.ndarray, int], float]


def learnable_left(task: np.ndarray, episode: int) -> float:
    """Reward rising with time on the left half of the first dimension (unit coordinates),
    constant elsewhere."""
    return min(1.0, episode / 2000.0) if task[0] < 0.5 else 0.3


def play(teacher: Teacher, n: int, reward: Reward = learnable_left, start: int = 0) -> np.ndarray:
    """``n`` episodes; returns their tasks ``(n, d)`` (rewards see unit-cube tasks)."""
    tasks = np.empty((n, teacher.task_space.dim))
    for i in range(n):
        tasks[i] = teacher.sample()
        teacher.update(tasks[i], reward(teacher.task_space.to_unit(tasks[i]), start + i))
    return tasks


# ---------------------------------------------------------------------- ALP
def test_alp_by_hand() -> None:
    t = RIAC(SPACE, max_region_size=20, alp_window_size=5)
    assert t.alp(np.array([])) == 0.0 and t.alp(np.array([1.0, 9.0])) == 0.0
    # n = 3, w = 3, h = 1: older = [0, 1], newer = [4] -> |0.5 - 4|
    assert t.alp(np.array([0.0, 1.0, 4.0])) == 3.5
    # n = 7 > w = 5, h = 2: older = r[2:5] (the odd extra goes to the older half), newer = r[5:]
    r = np.array([100.0, 100.0, 1.0, 2.0, 3.0, 10.0, 20.0])
    assert t.alp(r) == abs(2.0 - 15.0)
    # Huge rewards: finite means, the gap saturates at the largest float.
    big = np.array([1.7e308] * 4 + [-1.7e308] * 4)
    assert RIAC(SPACE, max_region_size=20).alp(big) == np.finfo(np.float64).max
    assert t.alp(big) == pytest.approx(1.7e308 - 1.7e308 / 3)
    assert t.alp(np.array([1.7e308] * 8)) == 0.0


def test_defaults_are_the_originals() -> None:
    t = RIAC(SPACE)
    assert (t.max_region_size, t.window, t.n_split_attempts, t.min_pairs) == (200, 200, 50, 10)
    assert t.min_dims_range_ratio == 1 / 15 and t.discard_ratio == 0.25 and t.n_discard == 50
    assert not t.sampling_in_leaves_only and t.low_reward_noise == 0.1 and t.reward_range is None
    assert RIAC(SPACE, max_region_size=150).min_pairs == 8  # ">= 150 / 20 = 7.5"
    assert get_class("r-iac") is RIAC and make("riac", SPACE).name == "riac"


# ---------------------------------------------------------------------- splits
def test_first_split_happens_at_m_plus_one_pairs_where_alp_differs() -> None:
    t = RIAC(TaskSpace.unit(2), max_region_size=100, seed=1)
    rng = np.random.default_rng(0)
    for i in range(101):
        x = rng.random(2)
        t.update(x, learnable_left(x, 20 * i))
        assert t.tree_.n_nodes == (1 if i < 100 else 3)
    assert len(t.tree_.buffers[0]) == 101  # the root keeps its pairs
    dim, threshold = t.tree_.split_dim[0], t.tree_.threshold[0]
    assert dim == 0 and abs(threshold - 0.5) < 0.2  # the cut separates progress from none
    lower, upper = t.tree_.buffers[1], t.tree_.buffers[2]
    assert len(lower) + len(upper) == 101 and min(len(lower), len(upper)) >= t.min_pairs
    assert (lower.tasks[:, 0] <= threshold).all() and (upper.tasks[:, 0] > threshold).all()
    # Children keep the order of the parent's pairs and get their own ALP.
    assert t.tree_.alps[1] == t.alp(lower.rewards) and t.tree_.alps[2] == t.alp(upper.rewards)


def test_samples_concentrate_on_the_region_with_progress() -> None:
    t = RIAC(TaskSpace.unit(2), seed=0)
    tasks = play(t, 4000)
    late = tasks[2000:]
    assert t.metrics()["n_splits"] >= 3
    assert (late[:, 0] < 0.5).mean() > 0.65  # uniform sampling gives 0.5
    assert 0.05 < t.metrics()["low_reward_share"] < 0.15
    assert 0.15 < t.metrics()["random_share"] < 0.25


def test_tasks_on_a_threshold_go_to_the_lower_child_only() -> None:
    t = RIAC(TaskSpace.unit(1), max_region_size=20, min_dims_range_ratio=0.0, seed=0)
    play(t, 21, lambda x, i: float(x[0] < 0.5) * i)
    assert t.tree_.n_nodes == 3
    threshold = t.tree_.threshold[0]
    assert t.tree_.route(np.array([threshold])) == [0, 1]
    assert t.tree_.route(np.array([np.nextafter(threshold, 2.0)])) == [0, 2]


def test_identical_tasks_give_up_the_split_and_drop_the_oldest_pairs() -> None:
    # The original retried such cuts forever; here each candidate gives up after MAX_CUT_DRAWS.
    t = RIAC(TaskSpace.unit(2), max_region_size=40, seed=0)
    task = np.array([0.25, 0.75])
    for i in range(41):
        t.update(task, float(i % 3))
    assert t.tree_.n_nodes == 1 and t.n_failed_splits_ == 1
    assert len(t.tree_.buffers[0]) == 41 - t.n_discard == 31
    assert t.n_abandoned_cuts_ == t.n_split_attempts
    np.testing.assert_array_equal(t.tree_.buffers[0].rewards, [float(i % 3) for i in range(10, 41)])


def test_no_region_narrower_than_the_ratio() -> None:
    t = RIAC(SPACE, max_region_size=30, min_dims_range_ratio=0.2, seed=3)
    play(t, 3000)
    widths = np.array([h - lo for lo, h in zip(t.tree_.low, t.tree_.high, strict=True)])
    assert t.tree_.n_nodes > 3 and widths.min() >= 0.2


def test_leaves_only_sampling_uses_leaves() -> None:
    t = RIAC(TaskSpace.unit(2), max_region_size=30, sampling_in_leaves_only=True, seed=0)
    play(t, 500)
    assert t.tree_.n_nodes > 3
    np.testing.assert_array_equal(t.regions(), t.tree_.leaves)
    assert 0 not in t.regions()


def test_low_reward_mode_samples_near_the_lowest_reward_inside_its_region(monkeypatch) -> None:
    t = RIAC(SPACE, max_region_size=30, seed=0)
    play(t, 200)
    monkeypatch.setattr(riac_module, "LOW_REWARD_RATIO", 1.0)
    for _ in range(50):
        node = None

        def pick(self: RIAC, _real=RIAC._pick_region) -> int:
            nonlocal node
            node = _real(self)
            return node

        monkeypatch.setattr(RIAC, "_pick_region", pick)
        unit = t.task_space.to_unit(t.sample())
        buffer = t.tree_.buffers[node]
        lowest = buffer.tasks[int(np.argmin(buffer.rewards))]
        margin = 1e-5 / (SPACE.high - SPACE.low)
        assert (unit >= t.tree_.low[node] + margin * 0.999).all()
        assert (unit <= t.tree_.high[node] - margin * 0.999).all()
        assert (np.abs(unit - lowest) * (SPACE.high - SPACE.low) < 0.6).all()  # 6 std of noise


def test_first_sample_of_low_reward_mode_is_uniform(monkeypatch) -> None:
    monkeypatch.setattr(riac_module, "LOW_REWARD_RATIO", 1.0)
    tasks = np.array([RIAC(SPACE, seed=s).sample() for s in range(200)])
    assert (tasks.min(axis=0) < SPACE.low + 0.1).all()
    assert (tasks.max(axis=0) > SPACE.high - 0.1).all()


# ---------------------------------------------------------------------- determinism and state
@pytest.mark.parametrize("seed", [0, 7])
def test_same_seed_same_stream(seed: int) -> None:
    a, b = RIAC(SPACE, seed=seed, **SMALL), RIAC(SPACE, seed=seed, **SMALL)
    np.testing.assert_array_equal(play(a, 600), play(b, 600))
    assert a.tree_.n_nodes > 5
    assert_same_state(a, b)
    other = RIAC(SPACE, seed=seed + 1, **SMALL)
    assert not np.array_equal(play(other, 50), play(RIAC(SPACE, seed=seed, **SMALL), 50))


def test_seed_none_and_zero_work() -> None:
    for seed in (None, 0):
        tasks = play(RIAC(SPACE, seed=seed, **SMALL), 300)
        assert ((tasks >= SPACE.low) & (tasks <= SPACE.high)).all()


@pytest.mark.parametrize("at", [0, 5, 20, 21, 22, 150, 601])
@pytest.mark.parametrize("via_file", [False, True])
def test_round_trip_continues_bit_for_bit(at: int, via_file: bool, tmp_path: Path) -> None:
    # 20 = just before the first split, 21 = the first split, 601 = many splits and drops.
    options = {**SMALL, "alp_window_size": 15, "reward_range": (-0.5, 1.5)}
    t = RIAC(SPACE, seed=4, **options)
    play(t, at)
    if via_file:
        loaded = Teacher.load(t.save(tmp_path / "riac"))
    else:
        loaded = RIAC(SPACE, seed=4, **options)
        loaded.load_state_dict(t.state_dict())
    assert_same_state(t, loaded)
    np.testing.assert_array_equal(play(t, 400, start=at), play(loaded, 400, start=at))
    assert_same_state(t, loaded)
    assert loaded.metrics() == t.metrics()


def test_round_trip_of_a_tree_with_failed_splits(tmp_path: Path) -> None:
    t = RIAC(TaskSpace.unit(1), max_region_size=20, seed=0)
    task = np.array([0.5])
    for i in range(45):
        t.update(task, float(i))
    assert t.n_failed_splits_ == 5  # at pairs 21, 26, ..., 41: 5 (= floor(20 / 4)) dropped each
    loaded = Teacher.load(t.save(tmp_path / "failed"))
    assert_same_state(t, loaded)
    np.testing.assert_array_equal(play(t, 200), play(loaded, 200))


class Boom(Exception):
    """Raised by a sabotaged split."""


@pytest.mark.parametrize("error", [Boom, KeyboardInterrupt])
def test_update_raising_in_the_split_changes_nothing(error: type[BaseException]) -> None:
    t, twin = RIAC(SPACE, seed=2, **SMALL), RIAC(SPACE, seed=2, **SMALL)
    play(t, 20)
    play(twin, 20)
    before = t.state_dict()
    task = t.sample()
    twin.sample()

    def sabotaged(self: RIAC, tasks: np.ndarray, low: np.ndarray, high: np.ndarray) -> None:
        self.rng_.random(5)  # draws, then fails
        raise error("sabotage")

    original = RIAC._draw_cut
    RIAC._draw_cut = sabotaged  # type: ignore[method-assign]
    try:
        with pytest.raises(error):
            t.update(task, 0.7)  # the 21st pair: a split
    finally:
        RIAC._draw_cut = original  # type: ignore[method-assign]
    assert json.dumps(t.state_dict()["meta"]) != json.dumps(before["meta"])  # sample() drew
    assert_same_state(t, twin)  # as if the update had not been called
    t.update(task, 0.7)
    twin.update(task, 0.7)
    assert t.tree_.n_nodes == 3
    assert_same_state(t, twin)


# ---------------------------------------------------------------------- bad values
@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"max_region_size": 0}, "max_region_size"),
        ({"max_region_size": 2.5}, "max_region_size"),
        ({"max_region_size": True}, "max_region_size"),
        ({"alp_window_size": 1}, "alp_window_size"),
        ({"n_split_attempts": 0}, "n_split_attempts"),
        ({"min_region_size": -1}, "min_region_size"),
        ({"max_region_size": 20, "min_region_size": 11}, "min_region_size = 11 leaves no"),
        ({"min_dims_range_ratio": 1.5}, "min_dims_range_ratio"),
        ({"min_dims_range_ratio": math.nan}, "min_dims_range_ratio"),
        ({"discard_ratio": -0.1}, "discard_ratio"),
        ({"sampling_in_leaves_only": "yes"}, "sampling_in_leaves_only"),
        ({"low_reward_noise": -1.0}, "low_reward_noise"),
        ({"low_reward_noise": math.inf}, "low_reward_noise"),
        ({"reward_range": (1.0, 0.0)}, "reward_range"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_parameters_are_refused(options: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RIAC(SPACE, **options)


@pytest.mark.parametrize(
    ("task", "reward"),
    [([2.5, 0.0], 0.1), ([1.0, math.nan], 0.1), ([1.0], 0.1), ([1.0, 0.0], math.inf),
     ([1.0, 0.0], "0.5"), ("ab", 0.1)],
)  # fmt: skip
def test_bad_inputs_are_refused_and_change_nothing(task: object, reward: object) -> None:
    t = RIAC(SPACE, seed=0, **SMALL)
    play(t, 30)
    before = t.state_dict()
    with pytest.raises(ValueError):
        t.update(task, reward)
    after = t.state_dict()
    assert json.dumps(before["meta"]) == json.dumps(after["meta"])


# ---------------------------------------------------------------------- hostile rewards
HOSTILE = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([1.7e308, -1.7e308, 5e-324, -0.0, 1e300, -1e300]),
)


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
@given(rewards=st.lists(HOSTILE, min_size=1, max_size=120), leaves=st.booleans())
def test_any_finite_rewards_give_tasks_in_bounds(rewards: list[float], leaves: bool) -> None:
    t = RIAC(SPACE, seed=1, max_region_size=8, n_split_attempts=5,
             sampling_in_leaves_only=leaves, min_dims_range_ratio=0.01)  # fmt: skip
    for r in rewards:
        task = t.sample()
        assert np.isfinite(task).all() and ((task >= SPACE.low) & (task <= SPACE.high)).all()
        t.update(task, r)
    assert np.isfinite(t.tree_.alps[: t.tree_.n_nodes]).all()
    fresh = RIAC(SPACE, **t.get_params())
    fresh.load_state_dict(t.state_dict())
    np.testing.assert_array_equal([t.sample() for _ in range(20)],
                                  [fresh.sample() for _ in range(20)])  # fmt: skip


def test_tiny_and_huge_task_spaces() -> None:
    for space in (TaskSpace([0.0], [1e-300]), TaskSpace([-1e300], [1e300])):
        t = RIAC(space, seed=0, max_region_size=10)
        tasks = play(t, 300, lambda x, i: float(x[0] < 0.3) * i)
        assert np.isfinite(tasks).all() and t.tree_.n_nodes > 1


# ---------------------------------------------------------------------- state validation
def saved(tmp_path: Path) -> Path:
    t = RIAC(SPACE, seed=5, **SMALL)
    play(t, 300)
    return t.save(tmp_path / "riac.npz")


EDITS = [
    ("parents root", _arr("parents", _put(0, 0)), "root"),
    ("parents pair", _arr("parents", _put(1, 2)), "'parents'"),
    ("split dim", _arr("split_dims", _put(0, 5)), "'split_dims'"),
    ("leaf split", _arr("split_dims", _put(-1, 0)), "'split_dims'"),
    ("threshold leaf", _arr("thresholds", _put(-1, 0.5)), "'thresholds'"),
    ("threshold NaN", _arr("thresholds", _put(0, math.nan)), "'thresholds'"),
    ("threshold edge", _arr("thresholds", _put(0, 0.01)), "min_dims_range_ratio"),
    ("threshold float32", _arr("thresholds", lambda a: a.astype(np.float32)), "float64"),
    ("parents float", _arr("parents", lambda a: a.astype(np.float64)), "integer"),
    ("counts", _arr("pair_counts", _put(0, 99)), "'pair_counts'"),
    ("counts short", _arr("pair_counts", lambda a: a[:-1]), "'pair_counts'"),
    ("tasks outside box", _arr("pair_tasks", lambda a: a[::-1].copy()), "outside its box"),
    ("tasks outside cube", _arr("pair_tasks", _put((0, 0), 1.5)), "unit cube"),
    ("tasks NaN", _arr("pair_tasks", _put((3, 1), math.nan)), "'pair_tasks' must be finite"),
    ("rewards inf", _arr("pair_rewards", _put(2, math.inf)), "'pair_rewards' must be finite"),
    ("rewards short", _arr("pair_rewards", lambda a: a[:-1]), "do not agree"),
    ("extra", lambda m, a: a.update(extra=np.zeros(1)), "unexpected arrays"),
    ("missing", lambda m, a: a.pop("pair_counts"), "'pair_counts' is missing"),
    ("counter", _scalar("n_failed_splits", -1), "n_failed_splits"),
    ("counter type", _scalar("n_random_samples", 1.5), "n_random_samples"),
    ("n_episodes", lambda m, a: m.update(n_episodes=3), "'n_episodes' is 3"),
    ("params", lambda m, a: m["params"].update(max_region_size=10), "'pair_counts'"),
]


@pytest.mark.parametrize(("edit", "match"), [e[1:] for e in EDITS], ids=[e[0] for e in EDITS])
def test_inconsistent_states_are_refused(edit: Callable[..., None], match: str,
                                         tmp_path: Path) -> None:  # fmt: skip
    used = RIAC(SPACE, seed=5, **SMALL)
    play(used, 40)
    assert_edit_refused(saved(tmp_path), edit, match, used)


def test_fuzzed_state_files_load_consistently_or_raise(tmp_path: Path) -> None:
    path = saved(tmp_path)
    content = members(path.read_bytes())
    rng = np.random.default_rng(3)
    target, loaded = tmp_path / "fuzzed.npz", 0
    for _ in range(200):
        target.write_bytes(flip_member_bit(content, rng))
        try:
            teacher = Teacher.load(target)
        except TeacherStateError:
            continue
        loaded += 1
        twin = RIAC(SPACE, **teacher.get_params())
        twin.load_state_dict(teacher.state_dict())
        for _ in range(20):
            task = teacher.sample()
            assert ((task >= SPACE.low) & (task <= SPACE.high)).all()
            np.testing.assert_array_equal(task, twin.sample())
            teacher.update(task, 0.5)
            twin.update(task, 0.5)
    assert loaded < 200


# ---------------------------------------------------------------------- the toy command
def test_toy_command_runs_the_baselines(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "toy"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        code = main(["toy", "--teacher", "riac", "covar-gmm", "--episodes", "2000", "--seeds",
                     "0", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert "riac" in printed and "covar-gmm" in printed
    states = sorted(out.rglob(TEACHER_STATE))
    assert len(list(out.rglob("summary.json"))) == 2 and len(states) == 2
    kinds = {type(Teacher.load(p)).__name__: Teacher.load(p).n_episodes_ for p in states}
    assert kinds == {"RIAC": 2000, "CovarGMM": 2000}
