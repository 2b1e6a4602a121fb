"""ADR (issue #23): the boundary rule, boundary sampling, parameters, state files, hostile input."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _helpers import assert_edit_refused, assert_same_state, edit_scalar, flip_member_bit, members
from _helpers import edit_array as _arr
from _helpers import put_value as _put
from spalp import TaskSpace
from spalp.teachers import ADR, Teacher, TeacherStateError, make

SPACE = TaskSpace([0.0, -1.0], [3.0, 5.0], names=("height", "gap"))
LINE = TaskSpace([0.0], [3.0])
SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])  # fmt: skip


def reward_of(task: np.ndarray) -> float:
    """Easy (200) inside a disc around (1, 1), hard (-10) outside."""
    return 200.0 if float(np.hypot(task[0] - 1.0, task[1] - 1.0)) < 1.5 else -10.0


def play(teacher: ADR, n: int, reward: Callable[[np.ndarray], float] = reward_of) -> np.ndarray:
    tasks = np.empty((n, teacher.task_space.dim))
    for i in range(n):
        tasks[i] = teacher.sample()
        teacher.update(tasks[i], reward(tasks[i]))
    return tasks


# ---------------------------------------------------------------------- defaults and the rule
def test_defaults_are_the_references() -> None:
    t = make("adr", SPACE, seed=0)
    assert isinstance(t, ADR)
    assert (t.max_reward_thr, t.min_reward_thr) == (180.0, 0.0)
    assert (t.boundary_sampling_p, t.queue_len, t.performance) == (0.7, 10, "reward")
    np.testing.assert_allclose(t._step, [3.0 / 30, 6.0 / 30])
    # The box starts as one point drawn uniformly (the reference's start without initial_dist).
    assert (t.low_ == t.high_).all() and SPACE.check(t.low_) is not None
    assert not np.array_equal(t.low_, make("adr", SPACE, seed=1).low_)


def test_a_point_box_queues_every_episode_at_both_bounds() -> None:
    t = ADR(LINE, init_task=[1.0], step_size=0.1, queue_len=2, seed=0)
    for _ in range(2):
        task = t.sample()
        assert task.tolist() == [1.0]
        t.update(task, 200.0)
    assert (t.low_[0], t.high_[0]) == (0.9, 1.1)
    assert t.n_decisions_ == 2 and t.n_expansions_ == 2
    assert t.low_queues_ == [[]] and t.high_queues_ == [[]]


def test_bounds_move_out_and_in_by_the_step_within_the_space() -> None:
    t = ADR(LINE, init_task=[0.05], step_size=0.1, queue_len=1, seed=0)
    t.update([0.05], 180.0)  # at the threshold: outwards, the lower bound clipped at 0
    assert (t.low_[0], t.high_[0]) == (0.0, 0.15000000000000002)
    t.update([0.15000000000000002], 0.0)  # at the lower threshold: inwards
    assert t.high_[0] == pytest.approx(0.05)
    t.update([0.0], -1.0)  # inwards, but not past the upper bound
    assert t.low_[0] == t.high_[0] == pytest.approx(0.05)
    t.update([0.05], 50.0)  # between the thresholds: both stay
    assert t.low_[0] == t.high_[0] == pytest.approx(0.05)
    assert (t.n_decisions_, t.n_expansions_, t.n_contractions_) == (6, 2, 2)


def test_a_task_off_the_bounds_queues_nothing_and_queues_decide_when_full() -> None:
    t = ADR(LINE, init_task=[1.0], step_size=0.5, queue_len=3, seed=0)
    t.low_[:], t.high_[:] = 0.5, 1.5
    t.update([1.0], 500.0)
    assert t.low_queues_ == [[]] and t.high_queues_ == [[]]
    t.update([0.5], 500.0)
    t.update([0.5 + 1e-12], 200.0)  # within ON_BOUND_TOL of the range: on the bound
    assert t.low_queues_ == [[500.0, 200.0]]
    t.update([0.5], -400.0)  # mean 100: between the thresholds, the queue empties
    assert t.low_[0] == 0.5 and t.low_queues_ == [[]] and t.n_decisions_ == 1


def test_the_upper_bound_moves_in_after_the_lower_one_of_the_same_episode() -> None:
    """A point box (both queues get the episode): the lower bound is decided first, the upper
    bound's inward move stops at it."""
    t = ADR(LINE, init_task=[1.0], step_size=0.1, queue_len=1, seed=0)
    t.update([1.0], 200.0)
    t.low_[:], t.high_[:] = 1.0, 1.0
    t.update([1.0], -5.0)
    assert t.low_[0] == t.high_[0] == 1.0 and t.n_contractions_ == 2


def test_each_dimension_has_its_own_queues() -> None:
    t = ADR(SPACE, init_task=[1.0, 1.0], step_size=[0.1, 0.2], queue_len=1, seed=0)
    t.update([1.0, 1.0], 200.0)
    np.testing.assert_allclose(t.low_, [0.9, 0.8])
    np.testing.assert_allclose(t.high_, [1.1, 1.2])
    t.update([0.9, 1.0], -5.0)  # on dimension 0's lower bound only
    np.testing.assert_allclose(t.low_, [1.0, 0.8])
    np.testing.assert_allclose(t.high_, [1.1, 1.2])


# ---------------------------------------------------------------------- sampling
def _grown(p: float, seed: int = 0) -> ADR:
    t = ADR(SPACE, init_task=[1.0, 1.0], boundary_sampling_p=p, seed=seed)
    t.low_[:], t.high_[:] = [0.5, 0.0], [2.0, 3.0]
    return t


def test_boundary_sampling_sets_one_dimension_to_a_bound_with_probability_p() -> None:
    t = _grown(0.7)
    tasks = t.sample_batch(20000)
    on_low, on_high = tasks == t.low_, tasks == t.high_
    at_bound = (on_low | on_high).sum(axis=1)
    assert at_bound.max() == 1
    assert abs(at_bound.mean() - 0.7) < 0.015
    assert abs(on_low.sum() / at_bound.sum() - 0.5) < 0.02
    assert abs(on_low[:, 0].sum() / at_bound.sum() - 0.25) < 0.02
    inside = tasks[at_bound == 0]
    assert ((inside >= t.low_) & (inside <= t.high_)).all()
    assert abs(inside[:, 0].mean() - 1.25) < 0.03  # uniform in the box
    assert t.n_boundary_samples_ == at_bound.sum()
    assert not (_grown(0.0).sample_batch(2000) == t.low_).any()


def test_a_dimension_at_both_space_bounds_gets_no_boundary_sample() -> None:
    """As the reference: when both bounds of the drawn dimension are the space's the task stays
    as drawn; when only one is, either bound is still picked with probability 1/2."""
    t = _grown(1.0)
    t.low_[:], t.high_[:] = [0.0, 0.0], [3.0, 3.0]  # dimension 0 spans the space
    tasks = t.sample_batch(4000)
    on_dim1 = (tasks[:, 1] == 0.0) | (tasks[:, 1] == 3.0)
    on_dim0 = (tasks[:, 0] == 0.0) | (tasks[:, 0] == 3.0)
    assert not on_dim0.any() and abs(on_dim1.mean() - 0.5) < 0.03
    t.low_[1] = -1.0  # dimension 1: the lower bound is the space's, the upper one is not
    tasks = t.sample_batch(4000)
    low_share = np.mean(tasks[:, 1] == -1.0) / np.mean(tasks[:, 1] % 1 == 0)
    assert abs(low_share - 0.5) < 0.04


def test_the_box_grows_over_the_easy_region_and_not_beyond() -> None:
    t = ADR(SPACE, init_task=[1.0, 1.0], seed=0)
    play(t, 6000)
    assert t.n_expansions_ > 10 and t.n_contractions_ > 0
    # The easy disc reaches [-0.5, 2.5] x [-0.5, 2.5]; edges wander a step or two beyond it.
    assert t.low_[0] <= 0.2 and 1.8 <= t.high_[0] <= 2.9
    assert -1.0 <= t.low_[1] <= 0.1 and 1.8 <= t.high_[1] <= 2.9


def test_same_seed_same_stream_and_seed_none_works() -> None:
    a, b = ADR(SPACE, seed=4), ADR(SPACE, seed=4)
    np.testing.assert_array_equal(play(a, 300), play(b, 300))
    assert_same_state(a, b)
    tasks = play(ADR(SPACE, seed=None), 200)
    assert ((tasks >= SPACE.low) & (tasks <= SPACE.high)).all()


# ---------------------------------------------------------------------- success as performance
def test_success_performance_queues_successes() -> None:
    t = ADR(LINE, init_task=[1.0], step_size=0.1, queue_len=2, performance="success",
            max_reward_thr=0.5, min_reward_thr=0.0, seed=0)  # fmt: skip
    t.update([1.0], -100.0, success=True)
    t.update([1.0], -100.0, success=np.bool_(False))
    assert (t.low_[0], t.high_[0]) == (0.9, 1.1)  # mean 0.5: outwards
    before = t.state_dict()
    for bad in ({}, {"success": 1}, {"success": "yes"}):
        with pytest.raises(ValueError, match="performance='success' needs update"):
            t.update([0.9], 1.0, **bad)
    assert_same_state(t, _loaded(before))


def _loaded(state: dict[str, Any]) -> ADR:
    params = {k: v for k, v in state["meta"]["params"].items()}
    out = ADR(TaskSpace.from_dict(state["meta"]["task_space"]), **params)
    out.load_state_dict(state)
    return out


# ---------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"step_size": 0.0}, "step_size"),
        ({"step_size": -1.0}, "step_size"),
        ({"step_size": math.inf}, "step_size"),
        ({"step_size": [0.1]}, "step_size must be None or 2 finite numbers > 0"),
        ({"step_size": "0.1"}, "step_size"),
        ({"step_size": True}, "step_size"),
        ({"max_reward_thr": math.nan}, "max_reward_thr"),
        ({"min_reward_thr": "0"}, "min_reward_thr"),
        ({"min_reward_thr": 180.0}, "min_reward_thr must be below max_reward_thr"),
        ({"init_task": [4.0, 0.0]}, r"init_task .*dimension 0 \(height\) is 4.0"),
        ({"init_task": [1.0]}, "init_task"),
        ({"boundary_sampling_p": 1.5}, "boundary_sampling_p"),
        ({"boundary_sampling_p": -0.1}, "boundary_sampling_p"),
        ({"queue_len": 0}, "queue_len"),
        ({"queue_len": 2.0}, "queue_len"),
        ({"performance": "return"}, "performance"),
        ({"performance": ["reward"]}, "performance"),
        ({"performance": "success"}, r"must lie in \[0, 1\], got 0.0 and 180.0"),
    ],
)
def test_bad_parameters_are_refused(options: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ADR(SPACE, **options)


def test_bad_options_through_the_registry_name_the_teacher() -> None:
    with pytest.raises(TypeError, match="bad options for teacher 'adr'"):
        make("adr", SPACE, fit_rate=10)


# ---------------------------------------------------------------------- hostile input
@SETTINGS
@given(rewards=st.lists(st.one_of(st.floats(allow_nan=False, allow_infinity=False),
                                  st.sampled_from([1.7e308, -1.7e308, 5e-324, 200.0, -5.0])),
                        min_size=1, max_size=120))  # fmt: skip
def test_any_finite_rewards_keep_the_box_inside_the_space(rewards: list[float]) -> None:
    t = ADR(SPACE, init_task=[1.0, 1.0], queue_len=2, boundary_sampling_p=0.9, seed=1)
    for r in rewards:
        task = t.sample()
        assert ((t.low_ <= task) & (task <= t.high_)).all()
        t.update(task, r)
        assert ((SPACE.low <= t.low_) & (t.low_ <= t.high_) & (t.high_ <= SPACE.high)).all()
    fresh = ADR(SPACE, **t.get_params())
    fresh.load_state_dict(t.state_dict())
    np.testing.assert_array_equal(t.sample_batch(5), fresh.sample_batch(5))


def test_huge_rewards_average_without_overflow() -> None:
    t = ADR(LINE, init_task=[1.0], queue_len=2, step_size=0.1, seed=0)
    t.update([1.0], 1.7e308)
    t.update([1.0], 1.7e308)
    assert t.n_expansions_ == 2


@pytest.mark.parametrize(("task", "reward"), [([9.0, 0.0], 1.0), ([1.0, 1.0], math.nan),
                                              ("1,1", 1.0), ([1.0, 1.0], "1")])  # fmt: skip
def test_bad_inputs_are_refused_and_change_nothing(task: object, reward: object) -> None:
    t = ADR(SPACE, init_task=[1.0, 1.0], seed=0)
    play(t, 30)
    before = t.state_dict()
    with pytest.raises(ValueError):
        t.update(task, reward)
    assert_same_state(t, _loaded(before))


# ---------------------------------------------------------------------- state
@pytest.mark.parametrize("at", [0, 1, 9, 10, 37, 400])
@pytest.mark.parametrize("options", [{}, {"init_task": [1.0, 1.0], "step_size": [0.2, 0.3]}])
def test_round_trip_continues_bit_for_bit(at: int, options: dict, tmp_path: Path) -> None:
    t = ADR(SPACE, seed=3, **options)
    play(t, at)
    loaded = Teacher.load(t.save(tmp_path / "adr"))
    via_dict = ADR(SPACE, seed=3, **options)
    via_dict.load_state_dict(t.state_dict())
    assert_same_state(t, loaded)
    future = play(t, 300)
    np.testing.assert_array_equal(future, play(loaded, 300))
    np.testing.assert_array_equal(future, play(via_dict, 300))
    assert_same_state(t, loaded)
    assert t.metrics() == loaded.metrics()


def test_metrics_report_the_box() -> None:
    t = ADR(SPACE, init_task=[1.0, 1.0], seed=0)
    play(t, 500)
    m = t.metrics()
    assert m["low_height"] == t.low_[0] and m["high_gap"] == t.high_[1]
    assert m["mean_width_fraction"] == pytest.approx(np.mean((t.high_ - t.low_) / [3.0, 6.0]))
    assert m["n_episodes"] == 500 and all(math.isfinite(v) for v in m.values())


def saved(tmp_path: Path, **options: Any) -> Path:
    t = ADR(SPACE, seed=5, init_task=[1.0, 1.0], **options)
    play(t, 205)
    assert any(t.low_queues_) and any(t.high_queues_)
    return t.save(tmp_path / "adr.npz")


EDITS = [
    ("low below", _arr("low", _put(0, -0.5)), "task low <= low <= high <= task high"),
    ("low above high", _arr("low", _put(1, 4.9)), "low <= high"),
    ("high NaN", _arr("high", _put(0, math.nan)), "'high' must be finite"),
    ("low shape", _arr("low", lambda a: a[:1]), r"'low' must have shape \(2\)"),
    ("count full", _arr("low_queue_counts", _put(0, 10)), r"counts in \[0, 9\]"),
    ("count negative", _arr("high_queue_counts", _put(1, -1)), r"counts in \[0, 9\]"),
    ("count dtype", _arr("low_queue_counts", lambda a: a.astype(float)), "integer array"),
    ("padding", _arr("low_queues", _put((0, 9), 1.0)), "entries past its count must be 0"),
    ("queue NaN", _arr("high_queues", _put((0, 0), math.nan)), "must be finite"),
    ("queues shape", _arr("high_queues", lambda a: a[:, :5]), r"shape \(2, 10\)"),
    ("missing", lambda m, a: a.pop("high_queue_counts"), "'high_queue_counts' is missing"),
    ("extra", lambda m, a: a.update(extra=np.zeros(1)), "unexpected arrays"),
    ("decisions", edit_scalar("n_decisions", 10**6), "need more than"),
    ("expansions", edit_scalar("n_expansions", 10**6), "exceed 'n_decisions'"),
    ("counter", edit_scalar("n_boundary_samples", -1), "'n_boundary_samples' must be >= 0"),
    ("extra scalar", edit_scalar("n_fits", 0), "unexpected scalars"),
    ("params", lambda m, a: m["params"].update(queue_len=0), "bad parameters.*queue_len"),
]


@pytest.mark.parametrize(("edit", "match"), [e[1:] for e in EDITS], ids=[e[0] for e in EDITS])
def test_inconsistent_states_are_refused(edit: Callable[..., None], match: str,
                                         tmp_path: Path) -> None:  # fmt: skip
    used = ADR(SPACE, seed=5, init_task=[1.0, 1.0])
    play(used, 50)
    assert_edit_refused(saved(tmp_path), edit, match, used)


def test_success_states_hold_zeros_and_ones(tmp_path: Path) -> None:
    options = {"performance": "success", "max_reward_thr": 0.6, "min_reward_thr": 0.1}
    t = ADR(SPACE, seed=5, init_task=[1.0, 1.0], **options)
    for _ in range(205):
        task = t.sample()
        t.update(task, 0.0, success=reward_of(task) > 0)
    path = t.save(tmp_path / "s.npz")
    row = int(np.flatnonzero(t.state_dict()["arrays"]["low_queue_counts"])[0])
    assert_edit_refused(path, _arr("low_queues", _put((row, 0), 0.5)), "0 or 1 values", t)


def test_fuzzed_state_files_load_consistently_or_raise(tmp_path: Path) -> None:
    path = saved(tmp_path)
    content = members(path.read_bytes())
    rng = np.random.default_rng(4)
    target, loaded = tmp_path / "fuzzed.npz", 0
    for _ in range(300):
        target.write_bytes(flip_member_bit(content, rng))
        try:
            teacher = Teacher.load(target)
        except TeacherStateError:
            continue
        loaded += 1
        assert isinstance(teacher, ADR)
        twin = ADR(teacher.task_space, **teacher.get_params())
        twin.load_state_dict(teacher.state_dict())
        for _ in range(60):
            task = teacher.sample()
            assert ((task >= SPACE.low) & (task <= SPACE.high)).all()
            np.testing.assert_array_equal(task, twin.sample())
            teacher.update(task, reward_of(task))
            twin.update(task, reward_of(task))
    assert 0 < loaded < 300


def test_the_point_mass_profile_options_grow_the_box_on_successes() -> None:
    from spalp.rl.profiles import get_profile

    profile = get_profile("point-mass")
    options = profile.teacher_options["adr"]
    t = make("adr", profile.task_space, seed=0, **options)
    assert t.performance == "success" and t.low_.tolist() == [0.0, 4.25, 2.0]
    for _ in range(400):
        task = t.sample()
        t.update(task, 0.0, success=bool(task[1] > 2.0))  # wide gates succeed
    assert t.n_expansions_ > 0
    assert (t.low_ <= [0.0, 4.25, 2.0]).all() and t.low_[1] >= 2.0 - t._step[1]
    with pytest.raises(ValueError, match="success"):
        t.update(t.sample(), 1.0)


@pytest.mark.parametrize("space", [TaskSpace([1e9], [1e9 + 10.0]), TaskSpace([-1e-3], [1e-3]),
                                   TaskSpace([0.1], [0.7])])  # fmt: skip
def test_bound_tasks_count_as_on_the_bound_after_the_unit_round_trip(space: TaskSpace) -> None:
    """Tasks reach ``update`` through ``to_unit`` / ``from_unit`` (and env echoes up to 1e-8
    off): a task drawn on a bound still feeds that bound's queue, an interior one does not."""
    width = float(space.high[0] - space.low[0])
    t = ADR(space, init_task=[float(space.low[0]) + width / 3], step_size=width / 7,
            queue_len=1, boundary_sampling_p=1.0, seed=0)  # fmt: skip
    t.update(t.sample(), 200.0)  # the point box: both bounds move out
    for _ in range(30):
        task = t.sample()
        side = "low" if task[0] == t.low_[0] else "high"
        before = (t.n_decisions_, t.low_.copy(), t.high_.copy())
        t.update(task, 50.0)  # between the thresholds: a decision, nothing moves
        assert t.n_decisions_ == before[0] + 1, side
        echo = task + (1e-9 if side == "low" else -1e-9) * (width >= 1.0)
        t.update(np.clip(echo, space.low, space.high), 50.0)
        assert t.n_decisions_ == before[0] + 2, side
    interior = (t.low_ + t.high_) / 2
    t.update(interior, 50.0)
    assert t.n_decisions_ == 62
