"""SPDL as psclklnk/spdl runs it (issue #21 item 6): keep_feasible on the trust region, the
performance constraint and the std bound; iterations counted from 0; the fallback judged against
the current, unclipped parameters; the iteration-driven schedule (``update_every=None`` and
``end_iteration``), its state and its validation; ``end_iteration`` a no-op for every other
registered teacher."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.optimize import NonlinearConstraint, OptimizeResult, minimize

import spalp.teachers.spdl as spdl_module
from _helpers import assert_edit_refused, assert_same_state
from _helpers import edit_scalar as _scalar
from _helpers import rewrite_state as rewrite
from spalp import TaskSpace
from spalp.teachers import SPDL, Teacher, TeacherStateError, available, make
from spalp.teachers._gaussian import Objectives, kl_between
from test_spdl import FAST, POINT_MASS, SPACE, easy_right, gaussian, play

#: The iteration-driven schedule: iterations end at end_iteration(), the first update ends the
#: third (iterations 0 and 1 only fill the buffer).
BY_CALLS = {**POINT_MASS, "update_every": None, "offset": 2}


@pytest.fixture(autouse=True)
def fewer_solver_iterations(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(spdl_module, "MAX_SOLVER_ITERATIONS", 40)


def iterations(teacher: SPDL, sizes: list[int], start: int = 0) -> np.ndarray:
    """One iteration per entry of ``sizes``: that many episodes, then ``end_iteration()``."""
    tasks = []
    for size in sizes:
        tasks.append(play(teacher, size, start=start))
        start += size
        teacher.end_iteration()
    return np.vstack(tasks) if tasks else np.empty((0, teacher.task_space.dim))


def spy_minimize(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """Record the arguments of every ``minimize`` call of the teacher (and run it)."""
    calls: list[dict[str, Any]] = []

    def spy(fun: Any, x0: np.ndarray, **kwargs: Any) -> OptimizeResult:
        calls.append({"x0": np.array(x0), **kwargs})
        return minimize(fun, x0, **kwargs)

    monkeypatch.setattr(spdl_module, "minimize", spy)
    return calls


# ---------------------------------------------------------------------- keep_feasible
@pytest.mark.parametrize(
    ("variant", "perf_lb", "n_perf"),
    [("spdl", 2.0, 0), ("spdl2", 1e9, 0), ("spdl2", 2.0, 1)],  # spdl2: before / once reached
)
def test_constraints_and_bounds_are_kept_feasible(variant: str, perf_lb: float, n_perf: int,
                                                  monkeypatch) -> None:  # fmt: skip
    calls = spy_minimize(monkeypatch)
    t = SPDL(SPACE, **FAST, variant=variant, perf_lb=perf_lb, kl_threshold=0.0, seed=0)
    play(t, 60)  # 5 updates; the std bound always applies (kl_threshold 0)
    assert len(calls) == 5 and t.n_rejected_ == 0 and t.n_skipped_ == 0
    for call in calls:
        trust, *perf = call["constraints"]
        assert (trust.lb, trust.ub) == (-np.inf, t.max_kl) and bool(np.all(trust.keep_feasible))
        assert len(perf) == n_perf  # spdl2 once the threshold is reached: P >= perf_lb
        for constraint in perf:
            assert (constraint.lb, constraint.ub) == (perf_lb, np.inf)
            assert bool(np.all(constraint.keep_feasible))
        assert bool(np.all(call["bounds"].keep_feasible))
    assert t.reached_ == (n_perf == 1)
    assert all(np.diag(t.chol_) >= np.array([0.2, 0.1875]) * (1 - 1e-12))


def test_a_clipped_start_outside_the_trust_region_keeps_p(monkeypatch) -> None:
    """p below the std bound with the bound active: the clipped start point lies outside the
    trust region (and every point inside the bound does). scipy refuses ``keep_feasible`` there
    with a ``ValueError``, which would stop the reference's run; here p stays (a rejection)."""
    narrow = {**POINT_MASS, "init_std": [0.05, 0.05], "kl_threshold": 0.0}
    t = SPDL(SPACE, **{**FAST, **narrow}, perf_lb=1e9, seed=0)
    play(t, 19)
    x_old = gaussian(t)
    x0 = x_old.copy()
    x0[2:4] = np.maximum(x0[2:4], np.log([0.2, 0.1875]))
    assert kl_between(t.mean_, t.chol_, x0)[0] > t.max_kl
    terms = Objectives((t.mean_, t.chol_), t._target, t.sample()[None, :], np.ones(1))
    trust = NonlinearConstraint(lambda x: terms.kl_step(x)[0], -np.inf, t.max_kl,
                                keep_feasible=True)  # fmt: skip
    with pytest.raises(ValueError, match="infeasible"):  # what scipy does with it
        minimize(lambda x: terms.kl_target(x), x0, jac=True, method="trust-constr",
                 constraints=[trust])  # fmt: skip
    calls = spy_minimize(monkeypatch)
    play(t, 1, start=19)
    assert (t.n_updates_, t.n_rejected_, len(calls), t.step_kl_) == (1, 1, 1, 0.0)
    np.testing.assert_array_equal(calls[0]["x0"], x0)
    assert bool(np.all(calls[0]["constraints"][0].keep_feasible))
    np.testing.assert_array_equal(gaussian(t), x_old)


# ---------------------------------------------------------------------- the fallback
def test_the_fallback_compares_with_the_unclipped_parameters(monkeypatch) -> None:
    """A result that the solver does not call a success is kept if it is feasible and better
    than the current parameters, not than the clipped start point (the reference's rule)."""
    narrow = {**POINT_MASS, "init_std": [0.19, 0.18], "kl_threshold": 0.0}  # just below

    def far_is_good(task: np.ndarray, i: int) -> float:  # high values far from the mean
        return float(np.sum(((task - np.array([0.0, 4.25])) / 0.19) ** 2))

    decisions = []
    for reward in (far_is_good, lambda task, i: -far_is_good(task, i)):
        t = SPDL(SPACE, **{**FAST, **narrow}, perf_lb=1e9, seed=0)  # maximise performance
        play(t, 19, reward)
        task = t.sample()
        rows = [*t.buffer_, (task, reward(task, 19), reward(task, 19))]
        terms = Objectives((t.mean_, t.chol_), t._target, np.array([r[0] for r in rows]),
                           np.array([r[1] for r in rows]))  # fmt: skip
        x_old = gaussian(t)
        x0 = np.maximum(x_old, np.r_[-np.inf, -np.inf, np.log([0.2, 0.1875]), -np.inf])
        assert kl_between(t.mean_, t.chol_, x0)[0] <= t.max_kl  # feasible, in the bounds
        better = terms.performance(x0)[0] > terms.performance(x_old)[0]

        def no_success(fun: Any, start: np.ndarray, **kwargs: Any) -> OptimizeResult:
            return OptimizeResult(x=np.array(start), success=False, status=0)  # x0 itself

        with monkeypatch.context() as patch:
            patch.setattr(spdl_module, "minimize", no_success)
            t.update(task, reward(task, 19))
        kept = t.n_rejected_ == 0
        np.testing.assert_array_equal(gaussian(t), x0 if kept else x_old)
        decisions.append((better, kept))
    # Judged against x0 itself the result would never improve: both would be rejected.
    assert decisions == [(True, True), (False, False)]


# ---------------------------------------------------------------------- iteration schedule
def test_end_iteration_schedule_counts_from_zero(monkeypatch) -> None:
    steps: list[int] = []
    real = SPDL._step
    monkeypatch.setattr(SPDL, "_step", lambda self, c, v, r: (steps.append(len(c)),
                                                              real(self, c, v, r))[1])  # fmt: skip
    t = SPDL(SPACE, **BY_CALLS, seed=0)
    play(t, 70)  # episodes alone never end an iteration
    assert (t.n_iterations, t.n_updates_, len(t.buffer_)) == (0, 0, 70)
    iterations(t, [0, 5])  # iterations 0 and 1: no update, the buffer keeps everything
    assert (t.n_iterations, t.n_updates_, len(t.buffer_)) == (2, 0, 75)
    iterations(t, [7])  # iteration 2 = offset: the first update, on all 82 episodes
    assert (t.n_iterations, t.n_updates_, len(t.buffer_)) == (3, 1, 0) and steps == [82]
    iterations(t, [4, 0, 6])  # every later iteration updates; an empty buffer makes none
    assert (t.n_iterations, t.n_updates_, steps) == (6, 3, [82, 4, 6])
    assert t.metrics()["n_updates"] == 3.0 and t.n_episodes_ == 92
    zero = SPDL(SPACE, **{**BY_CALLS, "offset": 0}, seed=0)
    iterations(zero, [3])
    assert zero.n_updates_ == 1  # offset 0: the end of the first iteration


def test_end_iteration_equals_the_episode_schedule() -> None:
    """Ending each iteration by a call after ``k`` episodes is ``update_every=k``."""
    by_calls = SPDL(SPACE, **{**FAST, "update_every": None}, seed=3)
    by_episodes = SPDL(SPACE, **FAST, seed=3)
    a = iterations(by_calls, [10] * 6)
    b = iterations(by_episodes, [10] * 6)  # end_iteration() is a no-op here
    np.testing.assert_array_equal(a, b)
    assert by_calls.n_updates_ == by_episodes.n_updates_ == 5
    for name in ("mean_", "chol_", "alpha_", "performance_", "step_kl_", "reached_"):
        assert np.array_equal(getattr(by_calls, name), getattr(by_episodes, name)), name
    assert "n_iterations" not in by_episodes.state_dict()["meta"]["scalars"]
    assert by_calls.state_dict()["meta"]["scalars"]["n_iterations"] == 6


def test_max_buffer_is_a_fifo_between_calls() -> None:
    t = SPDL(SPACE, **{**BY_CALLS, "max_buffer": 12}, seed=0)
    tasks = iterations(t, [20, 5, 0])
    assert len(t.buffer_) == 0 and t.n_updates_ == 1
    t2 = SPDL(SPACE, **{**BY_CALLS, "max_buffer": 12}, seed=0)
    play(t2, 25)
    np.testing.assert_array_equal([row[0] for row in t2.buffer_], tasks[-12:])


@pytest.mark.parametrize("at", [(3,), (10, 10), (10, 10, 4), (10, 10, 10, 7), (10, 0, 10, 10)])
@pytest.mark.parametrize("variant", ["spdl2", "spdl"])
@pytest.mark.parametrize("via_file", [False, True])
def test_saved_mid_run_continues_bit_for_bit(at: tuple[int, ...], variant: str, via_file: bool,
                                             tmp_path: Path) -> None:  # fmt: skip
    options = {**BY_CALLS, "variant": variant, "alpha_offset": 2, "max_buffer": 15}
    t = SPDL(SPACE, seed=4, **options)
    iterations(t, list(at[:-1]))
    play(t, at[-1])  # the last iteration is not yet ended
    if via_file:
        loaded = Teacher.load(t.save(tmp_path / "spdl"))
    else:
        loaded = SPDL(SPACE, seed=4, **options)
        loaded.load_state_dict(t.state_dict())
    assert_same_state(t, loaded)
    assert loaded.n_iterations == t.n_iterations == len(at) - 1
    start = sum(at)
    play(t, 3, start=start)
    play(loaded, 3, start=start)
    sizes = [0, 8, 10, 5]
    np.testing.assert_array_equal(iterations(t, sizes, start), iterations(loaded, sizes, start))
    assert_same_state(t, loaded)
    assert t.n_updates_ == loaded.n_updates_ >= 2
    assert json.dumps(loaded.metrics()) == json.dumps(t.metrics())


def test_end_iteration_raising_in_the_solver_changes_nothing(monkeypatch) -> None:
    t, twin = SPDL(SPACE, **BY_CALLS, seed=2), SPDL(SPACE, **BY_CALLS, seed=2)
    iterations(t, [10, 10])
    iterations(twin, [10, 10])
    play(t, 5)
    play(twin, 5)

    def sabotaged(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(spdl_module, "minimize", sabotaged)
        with pytest.raises(KeyboardInterrupt):
            t.end_iteration()
    assert_same_state(t, twin)
    assert t.n_iterations == 2 and len(t.buffer_) == 25
    t.end_iteration()
    twin.end_iteration()
    assert t.n_updates_ == 1 and t.n_iterations == 3
    assert_same_state(t, twin)


# ---------------------------------------------------------------------- state and parameters
def saved_by_calls(tmp_path: Path) -> Path:
    t = SPDL(SPACE, seed=5, **BY_CALLS)
    iterations(t, [10, 10, 10, 10])
    play(t, 4)
    return t.save(tmp_path / "spdl.npz")


EDITS = [
    ("missing", lambda m, a: m["scalars"].pop("n_iterations"), "'n_iterations' is missing"),
    ("negative", _scalar("n_iterations", -1), "'n_iterations' must be >= 0"),
    ("bool", _scalar("n_iterations", True), "'n_iterations' must be an integer"),
    ("too few", _scalar("n_iterations", 3), "'n_updates' is 2, 3 iterations with offset 2 make"),
    ("buffer", lambda m, a: m.update(n_episodes=3), "holds 4 episodes, more than 3 .the 3"),
]


@pytest.mark.parametrize(("edit", "match"), [e[1:] for e in EDITS], ids=[e[0] for e in EDITS])
def test_inconsistent_iteration_states_are_refused(edit: Any, match: str,
                                                   tmp_path: Path) -> None:  # fmt: skip
    path = saved_by_calls(tmp_path)
    assert Teacher.load(path).n_updates_ == 2
    used = SPDL(SPACE, seed=5, **BY_CALLS)
    assert_edit_refused(path, edit, match, used)


def test_iteration_state_checks_before_the_first_update(tmp_path: Path) -> None:
    t = SPDL(SPACE, seed=5, **BY_CALLS)
    iterations(t, [10, 10])
    path = t.save(tmp_path / "early.npz")
    drop = rewrite(path, lambda m, a: a.update({k: a[k][1:] for k in a if k.startswith("buf")}))
    with pytest.raises(TeacherStateError, match="before the first update the buffer holds all"):
        Teacher.load(drop)
    episodes = SPDL(SPACE, seed=5, **FAST)
    play(episodes, 15)
    path = episodes.save(tmp_path / "episodes.npz")
    with pytest.raises(TeacherStateError, match="'n_iterations' is kept only with"):
        Teacher.load(rewrite(path, _scalar("n_iterations", 1)))


@pytest.mark.parametrize("bad", [0, -1, True, False, 1.5, 2.0, "3", [3], math.nan])
def test_update_every_must_be_none_or_a_positive_int(bad: Any) -> None:
    with pytest.raises(ValueError, match=r"update_every must be None .* or an integer >= 1") as e:
        SPDL(SPACE, update_every=bad)
    assert repr(bad) in str(e.value)
    assert SPDL(SPACE, update_every=None).update_every is None
    assert SPDL(SPACE, update_every=np.int64(3)).update_every == 3
    assert type(SPDL(SPACE, update_every=np.int64(3)).update_every) is int


def test_defaults_move_with_the_counting(monkeypatch) -> None:
    """With the defaults (offset 5, 20 episodes) the first update ends episode 120, the 6th
    iteration: the reference's PPO callback counts from 0 (it ran after 6 rollouts)."""
    t = SPDL(SPACE, **POINT_MASS, seed=0)
    play(t, 119)
    assert t.n_updates_ == 0 and t.n_iterations == 5
    play(t, 1, start=119)
    assert t.n_updates_ == 1


# ---------------------------------------------------------------------- every teacher
SMALL = TaskSpace([0.0, -1.0], [1.0, 1.0], names=("a", "b"))


@pytest.mark.parametrize("name", available())
def test_every_teacher_has_end_iteration_a_no_op_but_for_spdl_by_calls(name: str) -> None:
    options: dict[str, Any] = {}
    if name in ("alp-gmm", "spalp", "covar-gmm"):
        options = {"fit_rate": 12, "k_range": (1, 2)}
    if name == "spalp":
        options["reward_range"] = (0.0, 1.0)
    teacher, twin = make(name, SMALL, seed=3, **options), make(name, SMALL, seed=3, **options)
    assert callable(teacher.end_iteration)
    if name != "spdl":
        assert type(teacher).end_iteration is Teacher.end_iteration
    for i in range(60):
        for t in (teacher, twin):
            task = t.sample()
            t.update(task, easy_right(task * 4.0, i) / 8.0, success=i % 3 == 0)
        if i % 7 == 0:
            before = teacher.state_dict()
            teacher.end_iteration()
            after = teacher.state_dict()
            assert json.dumps(before["meta"]) == json.dumps(after["meta"])
            assert before["arrays"].keys() == after["arrays"].keys()
            for key, value in before["arrays"].items():
                assert value.tobytes() == after["arrays"][key].tobytes(), key
    assert_same_state(teacher, twin)
    np.testing.assert_array_equal(teacher.sample_batch(4), twin.sample_batch(4))
