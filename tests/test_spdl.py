"""Tests of the SPDL / SPDL2 teacher: the Gaussian terms by hand, defaults, sampling and clipping,
the schedule and the buffer, the value hook, alpha, the std bound, both variants' behaviour and
the trust region, the solver's acceptance rules, determinism, bit-exact state round trips, state
validation, bad parameters, hostile rewards and the toy command."""

from __future__ import annotations

import itertools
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
from scipy.optimize import OptimizeResult, approx_fprime
from scipy.stats import multivariate_normal

import spalp.teachers.spdl as spdl_module
from _helpers import assert_edit_refused, assert_same_state
from _helpers import edit_array as _arr
from _helpers import edit_scalar as _scalar
from _helpers import put_value as _put
from _helpers import rewrite_state as rewrite
from spalp import TaskSpace
from spalp.cli import main
from spalp.records import TEACHER_STATE
from spalp.teachers import SPDL, Teacher, TeacherStateError, get_class, make
from spalp.teachers._gaussian import (
    Objectives,
    kl_between,
    kl_to_diagonal,
    log_density,
    n_params,
    pack,
    unpack,
)
from spalp.teachers.spdl import VARIANTS

# The 2-D point mass: (gate position, gate width) and the reference's distributions.
SPACE = TaskSpace([-4.0, 0.5], [4.0, 8.0], names=["position", "width"])
POINT_MASS = {
    "target_mean": [2.5, 0.5],
    "target_std": [4e-3, 3.75e-3],
    "init_mean": [0.0, 4.25],
    "init_std": [2.0, 1.875],
    "std_lower_bound": [0.2, 0.1875],
}
#: Frequent updates on few episodes, so that the tests stay fast: iterations of 10 episodes,
#: the first update at the end of the second (iterations count from 0, so offset 1).
FAST = {**POINT_MASS, "update_every": 10, "offset": 1}
Reward = Callable[[np.ndarray, int], float]


@pytest.fixture(autouse=True)
def fewer_solver_iterations(monkeypatch: pytest.MonkeyPatch) -> None:
    """Cheaper solves (the behaviour tests put the default back)."""
    monkeypatch.setattr(spdl_module, "MAX_SOLVER_ITERATIONS", 40)


def easy_right(task: np.ndarray, episode: int) -> float:
    """A return (task units) that is high for gates on the right and wide, up to 8."""
    return float(8.0 * math.exp(-0.5 * ((task[0] - 2.5) / 4.0) ** 2)
                 * (0.3 + 0.7 * math.exp(-(((task[1] - 0.5) / 6.0) ** 2))))  # fmt: skip


def play(teacher: Teacher, n: int, reward: Reward = easy_right, start: int = 0) -> np.ndarray:
    """``n`` episodes; returns their tasks ``(n, d)`` (rewards see task units)."""
    tasks = np.empty((n, teacher.task_space.dim))
    for i in range(n):
        tasks[i] = teacher.sample()
        teacher.update(tasks[i], reward(tasks[i], start + i))
    return tasks


def gaussian(t: SPDL) -> np.ndarray:
    return pack(t.mean_, t.chol_)


# ---------------------------------------------------------------------- the Gaussian terms
@pytest.mark.parametrize("d", [1, 2, 3])
def test_gaussian_terms_and_gradients_by_hand(d: int) -> None:
    rng = np.random.default_rng(d)

    def random_gaussian() -> tuple[np.ndarray, np.ndarray]:
        chol = np.tril(0.3 * rng.standard_normal((d, d)), -1) + np.diag(rng.uniform(0.5, 2.0, d))
        return rng.standard_normal(d), chol

    (mean, chol), old = random_gaussian(), random_gaussian()
    x = pack(mean, chol)
    assert x.shape == (n_params(d),)
    back = unpack(x, d)
    np.testing.assert_allclose(back[0], mean, rtol=0, atol=0)
    np.testing.assert_allclose(back[1], chol, rtol=1e-15)
    contexts, values = rng.standard_normal((40, d)), rng.standard_normal(40)
    cov, old_cov = chol @ chol.T, old[1] @ old[1].T
    np.testing.assert_allclose(
        log_density(mean, chol, contexts), multivariate_normal(mean, cov).logpdf(contexts)
    )
    target_mean, target_std = rng.standard_normal(d), rng.uniform(0.1, 1.0, d)
    terms = Objectives(old, (target_mean, target_std), contexts, values)
    ratio = multivariate_normal(mean, cov).pdf(contexts)
    ratio /= multivariate_normal(old[0], old_cov).pdf(contexts)
    assert terms.performance(x)[0] == pytest.approx(np.mean(ratio * values), rel=1e-10)

    def kl(m0: np.ndarray, s0: np.ndarray, m1: np.ndarray, s1: np.ndarray) -> float:
        gap = m1 - m0
        return 0.5 * (np.trace(np.linalg.solve(s1, s0)) + gap @ np.linalg.solve(s1, gap) - d
                      + math.log(np.linalg.det(s1) / np.linalg.det(s0)))  # fmt: skip

    assert terms.kl_step(x)[0] == pytest.approx(kl(old[0], old_cov, mean, cov), rel=1e-10)
    assert kl_between(*old, x)[0] == terms.kl_step(x)[0]
    expected = kl(mean, cov, target_mean, np.diag(target_std**2))
    assert terms.kl_target(x)[0] == pytest.approx(expected, rel=1e-10)
    assert kl_to_diagonal(x, target_mean, target_std)[0] == terms.kl_target(x)[0]
    for term in (terms.performance, terms.kl_step, terms.kl_target):
        numeric = approx_fprime(x, lambda y, term=term: term(y)[0], 1e-7)
        np.testing.assert_allclose(term(x)[1], numeric, rtol=1e-4, atol=1e-5)


def test_point_mass_kl_matches_the_reference_facts() -> None:
    t = SPDL(SPACE, **POINT_MASS)
    assert t.kl_to_target() == pytest.approx(9.5e5, rel=0.01)  # "about 9.5e5 (2D)"
    at_bound = pack(np.array([2.5, 0.5]), np.diag([0.2, 0.1875]))
    assert kl_to_diagonal(at_bound, *t._target)[0] == pytest.approx(2.5e3, rel=0.05)


# ---------------------------------------------------------------------- defaults and sampling
def test_defaults_and_generic_distributions() -> None:
    t = SPDL(SPACE)
    assert (t.max_kl, t.zeta, t.alpha_offset, t.offset, t.update_every, t.max_buffer) == (
        0.05, 1.6, 10, 5, 20, 1000,
    )  # fmt: skip
    assert (t.perf_lb, t.kl_threshold, t.variant) == (3.5, 8000.0, "spdl2")
    np.testing.assert_array_equal(t.mean_, [0.0, 4.25])  # the centre
    np.testing.assert_allclose(np.diag(t.chol_), [2.0, 1.875])  # range / 4
    np.testing.assert_allclose(t._target[1], [8e-3, 7.5e-3])  # range / 1000
    np.testing.assert_allclose(t._lower_std, [0.2, 0.1875])  # range / 40
    assert get_class("SPDL") is SPDL and make("spdl", SPACE).name == "spdl"
    assert t.get_params()["target_mean"] is None and "variant" in t.get_params()
    m = SPDL(SPACE, **POINT_MASS).metrics()
    names = {"kl_to_target", "alpha", "n_updates", "n_rejected", "mean_position", "std_width"}
    assert names <= m.keys()
    assert all(isinstance(v, float) for v in m.values())
    assert (m["mean_width"], m["std_position"]) == (4.25, 2.0)


def test_samples_follow_the_gaussian_and_are_clipped_to_the_bounds() -> None:
    t = SPDL(SPACE, **POINT_MASS, seed=0)
    tasks = np.array([t.sample() for _ in range(4000)])
    assert ((tasks >= SPACE.low) & (tasks <= SPACE.high)).all()
    inside = ((tasks > SPACE.low) & (tasks < SPACE.high)).all(axis=1)
    assert abs(tasks[inside, 0].mean()) < 0.1 and abs(tasks[inside, 1].mean() - 4.25) < 0.1
    assert 0.015 < (tasks[:, 0] == 4.0).mean() < 0.032  # P(N(0, 2^2) > 4) = 2.3 %, clipped
    cornered = SPDL(SPACE, init_mean=[4.0, 8.0], init_std=[1.0, 1.0], seed=1)
    tasks = np.array([cornered.sample() for _ in range(2000)])
    assert 0.4 < (tasks[:, 0] == 4.0).mean() < 0.6 and 0.4 < (tasks[:, 1] == 8.0).mean() < 0.6


# ---------------------------------------------------------------------- schedule and buffer
def spy_steps(monkeypatch: pytest.MonkeyPatch) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Record the arguments of every ``_step`` (and run it)."""
    calls: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    real = SPDL._step

    def step(self: SPDL, contexts: np.ndarray, values: np.ndarray, rewards: np.ndarray) -> None:
        calls.append((contexts.copy(), values.copy(), rewards.copy()))
        real(self, contexts, values, rewards)

    monkeypatch.setattr(SPDL, "_step", step)
    return calls


def test_schedule_first_update_sees_everything_then_one_iteration(monkeypatch) -> None:
    # Iterations count from 0, as the reference's PPO callback: offset 3 updates first at the
    # end of the 4th iteration (episode 40), then at the end of every one.
    calls = spy_steps(monkeypatch)
    t = SPDL(SPACE, **POINT_MASS, update_every=10, offset=3, seed=0)
    tasks = play(t, 39)
    assert calls == [] and len(t.buffer_) == 39 and t.n_updates_ == 0 and t.n_iterations == 3
    tasks = np.vstack([tasks, play(t, 1, start=39)])
    assert len(calls) == 1 and len(t.buffer_) == 0 and t.n_updates_ == 1
    np.testing.assert_array_equal(calls[0][0], tasks)  # task units, in order
    np.testing.assert_array_equal(calls[0][1], [easy_right(x, 0) for x in tasks])
    play(t, 25, start=40)
    assert [len(c[0]) for c in calls] == [40, 10, 10] and len(t.buffer_) == 5
    assert t.metrics()["buffer_size"] == 5.0 and t.n_iterations == 6
    t.end_iteration()  # a no-op with an int update_every: the episodes end the iterations
    assert len(calls) == 3 and len(t.buffer_) == 5 and t.n_iterations == 6


def test_buffer_is_a_fifo_of_max_buffer(monkeypatch) -> None:
    calls = spy_steps(monkeypatch)
    t = SPDL(SPACE, **POINT_MASS, update_every=10, offset=5, max_buffer=12, seed=0)
    tasks = play(t, 59)
    assert calls == [] and len(t.buffer_) == 12
    tasks = np.vstack([tasks, play(t, 1, start=59)])  # the end of the 6th iteration
    assert len(calls) == 1
    np.testing.assert_array_equal(calls[0][0], tasks[-12:])
    assert SPDL(SPACE, offset=0, update_every=3).offset == 0
    t0 = SPDL(SPACE, **POINT_MASS, offset=0, update_every=3, seed=0)
    t1 = SPDL(SPACE, **POINT_MASS, offset=1, update_every=3, seed=0)
    play(t0, 3)
    play(t1, 3)
    assert (t0.n_updates_, t1.n_updates_) == (1, 0)  # offset 0: the end of the first iteration
    play(t1, 3)
    assert t1.n_updates_ == 1  # offset 1: the end of the second


def test_value_hook_replaces_the_reward(monkeypatch) -> None:
    calls = spy_steps(monkeypatch)
    t = SPDL(SPACE, **FAST, variant="spdl", seed=0)
    for i in range(20):
        task = t.sample()
        value = {"value": 10.0 + i} if i % 2 else ({"value": None} if i % 4 else {})
        t.update(task, 0.5, **value, success=True)
    _, values, rewards = calls[0]
    np.testing.assert_array_equal(values, [10.0 + i if i % 2 else 0.5 for i in range(20)])
    np.testing.assert_array_equal(rewards, np.full(20, 0.5))
    before = t.state_dict()
    for bad in ("1.0", math.nan, math.inf, True, [1.0]):
        with pytest.raises(ValueError, match="value must be a finite real number"):
            t.update(t.task_space.low, 0.5, value=bad)
    assert json.dumps(t.state_dict()["meta"]) == json.dumps(before["meta"])


# ---------------------------------------------------------------------- alpha and the std bound
def test_alpha_is_zero_before_alpha_offset_then_the_formula(monkeypatch) -> None:
    calls = spy_steps(monkeypatch)
    t = SPDL(SPACE, **FAST, variant="spdl", alpha_offset=3, zeta=1.6, seed=0)
    alphas = []
    for i in range(5):
        kl_old = t.kl_to_target()
        play(t, 20 if i == 0 else 10, start=10 * i)
        alphas.append((t.alpha_, kl_old, float(np.mean(calls[-1][2]))))
    assert [alpha for alpha, _, _ in alphas[:2]] == [0.0, 0.0]  # updates 1 and 2 of 3
    for alpha, kl_old, mean_reward in alphas[2:]:
        assert alpha == pytest.approx(min(1.6 * max(mean_reward, 0.0) / kl_old, 1e5), rel=1e-12)
        assert alpha > 0.0
    assert t.metrics()["alpha"] == t.alpha_
    same = {"target_mean": [0.0, 4.25], "target_std": [2.0, 1.875]}  # KL(p || mu) = 0
    capped = SPDL(SPACE, **{**FAST, **same}, variant="spdl", alpha_offset=0, seed=0)
    play(capped, 20)  # alpha = zeta * mean / 1e-10, capped
    assert capped.alpha_ == spdl_module.ALPHA_CAP
    negative = SPDL(SPACE, **FAST, variant="spdl", alpha_offset=0, seed=0)
    play(negative, 20, lambda task, i: -1.0)
    assert negative.alpha_ == 0.0  # max(mean reward, 0)
    assert SPDL(SPACE, **FAST).alpha_ == 0.0


def test_std_bound_only_while_far_from_the_target() -> None:
    options = {**FAST, "perf_lb": -1e9, "max_kl": 0.5}  # always minimise KL, large steps
    bounded = SPDL(SPACE, **options, kl_threshold=0.0, seed=0)  # the bound always applies
    free = SPDL(SPACE, **options, kl_threshold=1e300, seed=0)  # never
    for _ in range(10):  # 9 updates of KL 0.5 each
        play(bounded, 10)
        play(free, 10)
        assert (np.diag(bounded.chol_) >= np.array([0.2, 0.1875]) * (1 - 1e-9)).all()
    assert (np.diag(free.chol_) < np.array([0.2, 0.1875])).any()
    assert bounded.kl_to_target() > free.kl_to_target()


# ---------------------------------------------------------------------- behaviour
def run_tracked(t: SPDL, updates: int, reward: Reward = easy_right) -> list[tuple[float, float]]:
    """Play ``updates`` iterations; (KL to target, KL(old || new)) after each update."""
    out = []
    play(t, t.update_every * t.offset)  # iterations 0 to offset - 1: no update
    for i in range(updates):
        old = (t.mean_, t.chol_)
        play(t, t.update_every, reward, start=i * t.update_every)
        out.append((t.kl_to_target(), kl_between(*old, gaussian(t))[0]))
    return out


@pytest.mark.parametrize("variant", ["spdl2", "spdl"])
def test_distribution_moves_to_the_target_inside_the_trust_region(variant, monkeypatch) -> None:
    monkeypatch.setattr(spdl_module, "MAX_SOLVER_ITERATIONS", 200)
    t = SPDL(SPACE, **FAST, variant=variant, alpha_offset=1, seed=0)
    start = t.kl_to_target()
    track = run_tracked(t, 12)
    for _, step in track:
        assert step <= t.max_kl * (1 + 1e-6)
    kls = [start] + [kl for kl, _ in track]
    assert kls[-1] < 0.5 * start
    assert sum(b < a for a, b in itertools.pairwise(kls)) >= 8
    assert t.mean_[0] > 0.5 and t.mean_[1] < 4.25  # towards (2.5, 0.5)
    if variant == "spdl2":
        assert t.reached_ and t.n_skipped_ == 0


def test_spdl2_before_reaching_perf_lb_maximises_performance() -> None:
    t = SPDL(SPACE, **FAST, perf_lb=1e9, seed=0)  # never reached
    start_kl = t.kl_to_target()
    track = run_tracked(t, 6)
    assert not t.reached_ and t.n_updates_ == 6 and t.metrics()["reached"] == 0.0
    assert all(step <= t.max_kl * (1 + 1e-6) for _, step in track)
    # The reward peaks at position 2.5 and grows as the width falls: the mean goes there.
    assert t.mean_[0] > 0.3 and t.mean_[1] < 4.25
    wide = SPDL(SPACE, **FAST, perf_lb=1e9, seed=0)
    run_tracked(wide, 6, lambda task, i: float(task[1] > 4.25))  # wide gates are easy
    assert wide.mean_[1] > 4.25 and wide.kl_to_target() > start_kl  # away from the target


def test_spdl2_once_reached_minimises_kl_and_stops_while_below() -> None:
    t = SPDL(SPACE, **FAST, perf_lb=2.0, seed=0)
    track = run_tracked(t, 4)
    assert t.reached_ and t.n_skipped_ == 0 and t.performance_ >= 2.0
    assert track[-1][0] < track[0][0]
    frozen = (t.mean_.copy(), t.chol_.copy())
    play(t, 30, lambda task, i: 1.0)  # performance falls below perf_lb: no update
    assert t.n_skipped_ == 3 and t.performance_ < 2.0 and t.reached_
    np.testing.assert_array_equal(t.mean_, frozen[0])
    np.testing.assert_array_equal(t.chol_, frozen[1])
    assert t.metrics()["n_skipped"] == 3.0 and t.step_kl_ == 0.0


# ---------------------------------------------------------------------- acceptance rules
def fake_solver(x_of: Callable[[np.ndarray, np.ndarray], np.ndarray], success: bool,
                results: list[np.ndarray]):  # fmt: skip
    """A ``minimize`` returning ``x_of(x0, unit gradient of the objective at x0)`` (also
    appended to ``results``)."""

    def solve(fun: Any, x0: np.ndarray, **kwargs: Any) -> OptimizeResult:
        grad = fun(x0)[1]
        results.append(x_of(np.array(x0), grad / np.linalg.norm(grad)))
        return OptimizeResult(x=results[-1].copy(), success=success, status=1 if success else 0)

    return solve


E0 = np.eye(5)[0]  # the packed vector's first entry: the mean position
LOG_STD = np.eye(5)[2]  # log L_00


@pytest.mark.parametrize(
    ("x_of", "success", "kept"),
    [
        (lambda x, g: x + np.nan * E0, True, False),  # non-finite
        (lambda x, g: x + 800.0 * LOG_STD, True, False),  # exp(log L) = inf
        (lambda x, g: x + 0.01 * E0, True, True),  # the solver's success: kept
        (lambda x, g: x, True, True),  # no move: a step of KL 0 (never below)
        (lambda x, g: x + 3.0 * E0, True, True),  # even outside the trust region (as the reference)
        (lambda x, g: x + 3.0 * E0, False, False),  # no success, infeasible
        (lambda x, g: x - 1e-3 * g, False, True),  # no success, feasible and better
        (lambda x, g: x + 1e-3 * g, False, False),  # no success, feasible but worse
    ],
)
def test_solver_results_kept_or_rejected(x_of, success: bool, kept: bool, monkeypatch) -> None:
    t = SPDL(SPACE, **FAST, perf_lb=1e9, seed=0)  # maximise performance
    play(t, 19)
    x_before, results = gaussian(t), []
    monkeypatch.setattr(spdl_module, "minimize", fake_solver(x_of, success, results))
    play(t, 1, start=19)
    assert t.n_updates_ == 1 and t.n_rejected_ == (0 if kept else 1)
    if kept:
        np.testing.assert_array_equal(gaussian(t), results[0])
        assert t.step_kl_ == max(kl_between(*unpack(x_before, 2), gaussian(t))[0], 0.0)
    else:
        np.testing.assert_array_equal(gaussian(t), x_before)
        assert t.step_kl_ == 0.0
    SPDL(SPACE, **t.get_params()).load_state_dict(t.state_dict())  # a consistent state


class Boom(Exception):
    """Raised by a sabotaged solver."""


@pytest.mark.parametrize("error", [Boom, KeyboardInterrupt, ValueError])
def test_update_raising_in_the_solver_changes_nothing(error, monkeypatch) -> None:
    t, twin = SPDL(SPACE, **FAST, seed=2), SPDL(SPACE, **FAST, seed=2)
    play(t, 19)
    play(twin, 19)
    task = t.sample()
    np.testing.assert_array_equal(task, twin.sample())

    def sabotaged(*args: Any, **kwargs: Any) -> None:
        raise error("sabotage")

    with monkeypatch.context() as patch:
        patch.setattr(spdl_module, "minimize", sabotaged)
        if error is ValueError:  # what the solver may raise on bad numbers: a rejected result
            t.update(task, 0.7)
            assert t.n_rejected_ == 1 and len(t.buffer_) == 0
            return
        with pytest.raises(error):
            t.update(task, 0.7)  # the 20th episode: an update
    assert_same_state(t, twin)
    t.update(task, 0.7)
    twin.update(task, 0.7)
    assert t.n_updates_ == 1
    assert_same_state(t, twin)


# ---------------------------------------------------------------------- determinism and state
def test_same_seed_same_stream_different_seeds_differ() -> None:
    a, b = SPDL(SPACE, **FAST, seed=7), SPDL(SPACE, **FAST, seed=7)
    np.testing.assert_array_equal(play(a, 60), play(b, 60))
    assert a.n_updates_ == 5
    assert_same_state(a, b)
    assert not np.array_equal(play(SPDL(SPACE, **FAST, seed=8), 30),
                              play(SPDL(SPACE, **FAST, seed=7), 30))  # fmt: skip
    for seed in (None, 0):
        tasks = play(SPDL(SPACE, **FAST, seed=seed), 25)
        assert ((tasks >= SPACE.low) & (tasks <= SPACE.high)).all()


@pytest.mark.parametrize(
    ("at", "variant"), [(0, "spdl2"), (13, "spdl2"), (20, "spdl2"), (47, "spdl2"), (47, "spdl")]
)
@pytest.mark.parametrize("via_file", [False, True])
def test_round_trip_continues_bit_for_bit(at: int, variant: str, via_file: bool,
                                          tmp_path: Path) -> None:  # fmt: skip
    # 13: before the first update, 20: just after it, 47: mid-iteration after several.
    options = {**FAST, "variant": variant, "alpha_offset": 2, "max_buffer": 15}
    t = SPDL(SPACE, seed=4, **options)
    for i in range(at):
        task = t.sample()
        t.update(task, easy_right(task, i), **({"value": 0.5 * i} if i % 3 == 0 else {}))
    if via_file:
        loaded = Teacher.load(t.save(tmp_path / "spdl"))
    else:
        loaded = SPDL(SPACE, seed=4, **options)
        loaded.load_state_dict(t.state_dict())
    assert_same_state(t, loaded)
    assert json.dumps(loaded.metrics()) == json.dumps(t.metrics())  # NaN before an update
    np.testing.assert_array_equal(play(t, 25, start=at), play(loaded, 25, start=at))
    assert_same_state(t, loaded)
    assert json.dumps(loaded.metrics()) == json.dumps(t.metrics())


def saved(tmp_path: Path, **options: Any) -> Path:
    t = SPDL(SPACE, seed=5, **{**FAST, **options})
    play(t, 35)
    return t.save(tmp_path / "spdl.npz")


EDITS = [
    ("mean NaN", _arr("mean", _put(0, math.nan)), "'mean' must be finite"),
    ("mean shape", _arr("mean", lambda a: a[:1]), "'mean' must have shape"),
    ("mean float32", _arr("mean", lambda a: a.astype(np.float32)), "float64"),
    ("chol upper", _arr("chol", _put((0, 1), 0.1)), "lower triangular"),
    ("chol diagonal", _arr("chol", _put((1, 1), -0.1)), "positive diagonal"),
    ("chol zero", _arr("chol", _put((0, 0), 0.0)), "positive diagonal"),
    ("chol inf", _arr("chol", _put((1, 0), math.inf)), "'chol' must be finite"),
    ("chol shape", _arr("chol", lambda a: a[:, :1]), "'chol' must have shape"),
    ("chol huge", _arr("chol", _put((1, 0), 1e300)), "infinite KL"),
    ("contexts outside", _arr("buffer_contexts", _put((0, 1), 9.0)), "outside the task bounds"),
    ("contexts NaN", _arr("buffer_contexts", _put((1, 0), math.nan)), "must be finite"),
    ("values inf", _arr("buffer_values", _put(2, math.inf)), "'buffer_values' must be finite"),
    ("values short", _arr("buffer_values", lambda a: a[:-1]), "'buffer_values' must have shape"),
    ("rewards short", _arr("buffer_rewards", lambda a: a[1:]), "'buffer_rewards' must have"),
    ("buffer long", _arr("buffer_contexts", lambda a: np.vstack([a, a[:1]])), "buffer_values"),
    ("extra", lambda m, a: a.update(extra=np.zeros(1)), "unexpected arrays"),
    ("missing", lambda m, a: a.pop("chol"), "'chol' is missing"),
    ("n_updates", _scalar("n_updates", 7), "'n_updates' is 7"),
    ("n_updates type", _scalar("n_updates", 1.5), "n_updates"),
    ("n_rejected", _scalar("n_rejected", 9), "exceed 'n_updates'"),
    ("n_skipped", _scalar("n_skipped", 5), "'n_skipped'"),
    ("reached type", _scalar("reached", "yes"), "reached"),
    ("alpha", _scalar("alpha", 0.5), "'alpha'"),
    ("step_kl", _scalar("step_kl", -1.0), "'step_kl'"),
    ("performance", _scalar("performance", {"__float__": "nan"}), "'performance'"),
    ("n_episodes", lambda m, a: m.update(n_episodes=36), "'buffer_contexts' holds 5"),
    ("n_episodes far", lambda m, a: m.update(n_episodes=95), "'n_updates' is 2"),
    ("params", lambda m, a: m["params"].update(update_every=5), "'n_updates' is 2"),
    ("rng", lambda m, a: m["rng"].update(bit_generator="MT19937"), "PCG64"),
]


@pytest.mark.parametrize(("edit", "match"), [e[1:] for e in EDITS], ids=[e[0] for e in EDITS])
def test_inconsistent_states_are_refused(edit: Callable[..., None], match: str,
                                         tmp_path: Path) -> None:  # fmt: skip
    used = SPDL(SPACE, seed=5, **FAST)
    play(used, 12)
    assert_edit_refused(saved(tmp_path), edit, match, used)


def test_variant_specific_state_checks(tmp_path: Path) -> None:
    spdl_path = saved(tmp_path, variant="spdl")
    with pytest.raises(TeacherStateError, match="variant 'spdl'"):
        Teacher.load(rewrite(spdl_path, _scalar("reached", True)))
    with pytest.raises(TeacherStateError, match="'alpha' must be in"):
        Teacher.load(rewrite(spdl_path, _scalar("alpha", 2e5)))
    with pytest.raises(TeacherStateError, match="before update alpha_offset"):
        Teacher.load(rewrite(spdl_path, _scalar("alpha", 0.5)))  # 2 updates < 10
    fresh = SPDL(SPACE, seed=5, **FAST)
    fresh.save(tmp_path / "fresh.npz")
    with pytest.raises(TeacherStateError, match="'reached' is set before any update"):
        Teacher.load(rewrite(tmp_path / "fresh.npz", _scalar("reached", True)))


# ---------------------------------------------------------------------- bad values
@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"target_mean": [2.5]}, "target_mean must be None or 2 finite numbers inside"),
        ({"target_mean": [9.0, 0.5]}, r"dimension 0 \(position\) is 9.0, allowed \[-4.0, 4.0\]"),
        ({"target_mean": "ab"}, "target_mean"),
        ({"target_mean": [True, 1.0]}, "target_mean"),
        ({"target_std": [0.0, 1.0]}, "target_std must be None or 2 finite numbers > 0"),
        ({"target_std": [1.0, math.inf]}, "target_std"),
        ({"target_std": np.ones((2, 1))}, "target_std"),
        ({"init_mean": [0.0, 0.1]}, "init_mean"),
        ({"init_mean": [0.0, 10**400]}, "init_mean"),
        ({"init_std": [-1.0, 1.0]}, "init_std"),
        ({"init_std": 1.0}, "init_std"),
        ({"std_lower_bound": [0.1, math.nan]}, "std_lower_bound"),
        ({"std_lower_bound": [0.1, 0.1, 0.1]}, "std_lower_bound"),
        ({"max_kl": 0.0}, "max_kl"),
        ({"max_kl": math.inf}, "max_kl"),
        ({"zeta": -1.0}, "zeta"),
        ({"zeta": "1"}, "zeta"),
        ({"alpha_offset": -1}, "alpha_offset"),
        ({"alpha_offset": True}, "alpha_offset"),
        ({"offset": 1.5}, "offset"),
        ({"update_every": 0}, "update_every"),
        ({"max_buffer": 0}, "max_buffer"),
        ({"max_buffer": 10.0}, "max_buffer"),
        ({"perf_lb": math.nan}, "perf_lb"),
        ({"kl_threshold": -1.0}, "kl_threshold"),
        ({"variant": "spdl3"}, "unknown variant 'spdl3'; allowed: spdl2, spdl"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_parameters_are_refused(options: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SPDL(SPACE, **options)


def test_too_narrow_space_for_the_defaults() -> None:
    with pytest.raises(ValueError, match="too narrow for the default target_std"):
        SPDL(TaskSpace([0.0], [1e-322]))
    SPDL(TaskSpace([0.0], [1e-322]), target_std=[1e-323], std_lower_bound=[1e-323])


# ---------------------------------------------------------------------- hostile rewards
HOSTILE = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([1.7e308, -1.7e308, 5e-324, -0.0, 1e300, -1e300]),
)


@settings(max_examples=15, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
@given(rewards=st.lists(HOSTILE, min_size=1, max_size=20), variant=st.sampled_from(VARIANTS))
def test_any_finite_rewards_give_tasks_in_bounds(rewards: list[float], variant: str) -> None:
    t = SPDL(SPACE, seed=1, variant=variant, update_every=4, offset=1, alpha_offset=1)
    for i, r in enumerate(rewards):
        task = t.sample()
        assert np.isfinite(task).all() and ((task >= SPACE.low) & (task <= SPACE.high)).all()
        t.update(task, r, **({"value": -r} if i % 2 else {}))
    assert np.isfinite(gaussian(t)).all() and math.isfinite(t.kl_to_target())
    fresh = SPDL(SPACE, **t.get_params())
    fresh.load_state_dict(t.state_dict())
    tasks = [t.sample() for _ in range(5)]
    np.testing.assert_array_equal(tasks, [fresh.sample() for _ in range(5)])


def test_tiny_and_huge_task_spaces() -> None:
    for space in (TaskSpace([0.0, 0.0], [1e-300, 1e-300]), TaskSpace([-1e300] * 2, [1e300] * 2)):
        t = SPDL(space, seed=0, update_every=5, offset=0, perf_lb=0.5)
        centre = space.low[0] / 2 + space.high[0] / 2
        play(t, 30, lambda x, i, centre=centre: float(x[0] < centre))
        assert t.n_updates_ == 6 and np.isfinite(gaussian(t)).all()
        assert math.isfinite(t.kl_to_target())


def test_no_global_rng_touched() -> None:
    np.random.seed(1234)  # noqa: NPY002
    state = np.random.get_state()  # noqa: NPY002
    play(SPDL(SPACE, **FAST, seed=0), 25)
    after = np.random.get_state()  # noqa: NPY002
    assert state[0] == after[0] and np.array_equal(state[1], after[1]) and state[2:] == after[2:]


# ---------------------------------------------------------------------- the toy command
def test_toy_command_runs_spdl(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "toy"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        code = main(["toy", "--teacher", "spdl", "--episodes", "300", "--seeds", "0", "--out",
                     str(out), "--quiet"])  # fmt: skip
    assert code == 0 and "spdl" in capsys.readouterr().out
    (state,) = out.rglob(TEACHER_STATE)
    teacher = Teacher.load(state)
    # 15 iterations of 20 episodes; iterations 5 to 14 (counted from 0) update.
    assert type(teacher) is SPDL and teacher.n_episodes_ == 300 and teacher.n_updates_ == 10
