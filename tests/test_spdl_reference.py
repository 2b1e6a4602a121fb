"""SPDL as psclklnk/spdl runs it (issue #21 item 6): keep_feasible on the trust region, the
performance constraint and the std bound; the fallback judged against the current, unclipped
parameters."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.optimize import NonlinearConstraint, OptimizeResult, minimize

import spalp.teachers.spdl as spdl_module
from spalp.teachers import SPDL
from spalp.teachers._gaussian import Objectives, kl_between
from test_spdl import FAST, POINT_MASS, SPACE, gaussian, play


@pytest.fixture(autouse=True)
def fewer_solver_iterations(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(spdl_module, "MAX_SOLVER_ITERATIONS", 40)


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
