"""Tests of SPALP: the squashing function, the alpha solver, and the teacher's regularisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from spalp import TaskSpace
from spalp.teachers import ALPGMM, SPALP, make, solve_alpha, squash


def mean_squashed(rewards: np.ndarray, alpha: float) -> float:
    return float(np.mean(squash(np.asarray(rewards, dtype=np.float64), alpha)))


# ---------------------------------------------------------------------- squash by hand
def test_squash_values_by_hand() -> None:
    # f_a(x) = -a (1 - exp(x / a)).
    assert squash(-1.0, 0.5) == pytest.approx(-0.5 * (1.0 - math.exp(-2.0)), rel=1e-15)
    assert float(squash(-1.0, 0.5)) == pytest.approx(-0.43233235838169365, rel=1e-14)
    assert squash(-0.5, 1.0) == pytest.approx(-(1.0 - math.exp(-0.5)), rel=1e-15)
    assert squash(0.0, 0.3) == 0.0
    np.testing.assert_allclose(
        squash(np.array([-1.0, -0.25, 0.0]), 2.0),
        [-2.0 * (1 - math.exp(-0.5)), -2.0 * (1 - math.exp(-0.125)), 0.0],
        rtol=1e-15,
    )


def test_squash_infinite_alpha_is_identity() -> None:
    x = np.array([-1.0, -0.3, 0.0])
    out = squash(x, math.inf)
    np.testing.assert_array_equal(out, x)
    assert out is not x


def test_squash_stable_for_tiny_and_huge_alpha() -> None:
    # Tiny alpha: f_a(x) -> -a for x < 0 (no overflow, no NaN).
    assert squash(-1.0, 1e-300) == pytest.approx(-1e-300, rel=1e-12)
    assert squash(-1.0, 1e-3) == pytest.approx(-1e-3, rel=1e-12)
    # Huge alpha: f_a(x) -> x (expm1 keeps full precision where 1 - exp would lose it all).
    assert squash(-1.0, 1e300) == pytest.approx(-1.0, rel=1e-15)
    assert squash(-1.0, 1e12) == pytest.approx(-1.0 + 0.5e-12, rel=1e-15)
    assert squash(-1e-20, 1.0) == pytest.approx(-1e-20, rel=1e-15)


@pytest.mark.parametrize("alpha", [0.0, -1.0, math.nan])
def test_squash_rejects_bad_alpha(alpha: float) -> None:
    with pytest.raises(ValueError, match="alpha must be > 0"):
        squash(-0.5, alpha)


# ---------------------------------------------------------------------- squash properties
alphas = st.floats(min_value=-9.0, max_value=9.0).map(lambda e: 10.0**e)
unit_neg = st.floats(min_value=-1.0, max_value=0.0)


@settings(max_examples=200, deadline=None)
@given(x1=unit_neg, x2=unit_neg, alpha=alphas)
def test_squash_monotone_and_maps_into_minus_alpha_zero(x1: float, x2: float, alpha: float) -> None:
    lo, hi = min(x1, x2), max(x1, x2)
    f_lo, f_hi = float(squash(lo, alpha)), float(squash(hi, alpha))
    assert f_lo <= f_hi
    for f in (f_lo, f_hi):
        assert -alpha <= f <= 0.0
        assert math.isfinite(f)
    # Never squashes more than the identity: f_a(x) >= x on [-1, 0].
    assert f_lo >= lo - 1e-15


# ---------------------------------------------------------------------- solve_alpha by hand
@pytest.mark.parametrize(("alpha", "bound"), [(1.0, -0.4), (0.5, -0.4), (3.0, -0.9), (0.2, -0.1)])
def test_solve_alpha_all_rewards_equal(alpha: float, bound: float) -> None:
    # All rewards equal to c: mean f_a = f_a(c) = r_b  <=>  c = a log(1 + r_b / a).
    c = alpha * math.log1p(bound / alpha)
    got = solve_alpha(np.full(250, c), bound)
    assert got == pytest.approx(alpha, rel=1e-9)


def test_solve_alpha_two_valued_window() -> None:
    # Half 0, half -1: f_a(-1) = 2 r_b, i.e. a (1 - exp(-1/a)) = 0.6 for r_b = -0.3.
    x = np.array([0.0, -1.0] * 50)
    a = solve_alpha(x, -0.3)
    assert a is not None
    assert a * (1.0 - math.exp(-1.0 / a)) == pytest.approx(0.6, abs=1e-10)


def test_solve_alpha_off_when_mean_at_or_above_bound() -> None:
    assert solve_alpha(np.full(10, -0.4), -0.4) is None  # mean exactly r_b
    assert solve_alpha(np.full(10, -0.2), -0.4) is None
    assert solve_alpha(np.zeros(10), -0.4) is None  # all 0
    assert solve_alpha(np.array([-1.0, 0.2]), -0.4) is None


@pytest.mark.parametrize("bound", [-0.01, -0.4, -0.999])
def test_solve_alpha_all_minus_one(bound: float) -> None:
    # a (1 - exp(-1/a)) = -r_b: tiny a for r_b near 0 (mean far below r_b), huge near -1.
    a = solve_alpha(np.full(50, -1.0), bound)
    assert a is not None and a > 0
    assert mean_squashed(np.full(50, -1.0), a) == pytest.approx(bound, abs=1e-10)
    if bound == -0.01:
        assert a == pytest.approx(0.01, rel=1e-9)  # exp(-100) is negligible
    if bound == -0.999:
        assert a > 400.0


def test_solve_alpha_mean_just_below_bound() -> None:
    x = np.full(100, -0.4)
    x[0] -= 1e-9  # mean 1e-11 below r_b: an extremely weak squashing (huge alpha)
    a = solve_alpha(x, -0.4)
    assert a is not None and a > 1e6 and math.isfinite(a)
    assert mean_squashed(x, a) == pytest.approx(-0.4, abs=1e-12)


@pytest.mark.parametrize(
    ("rewards", "bound", "match"),
    [
        (np.array([]), -0.4, "non-empty 1-D"),
        (np.zeros((2, 2)), -0.4, "non-empty 1-D"),
        (np.zeros(3), 0.0, r"reward_bound must be in \(-1, 0\)"),
        (np.zeros(3), -1.0, r"reward_bound must be in \(-1, 0\)"),
        (np.zeros(3), 0.3, r"reward_bound must be in \(-1, 0\)"),
    ],
)
def test_solve_alpha_bad_inputs(rewards: np.ndarray, bound: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        solve_alpha(rewards, bound)


# ---------------------------------------------------------------------- solve_alpha properties
windows = st.lists(unit_neg, min_size=1, max_size=300)
bounds = st.floats(min_value=-0.99, max_value=-0.01)


@settings(max_examples=300, deadline=None)
@given(rewards=windows, bound=bounds)
def test_solved_alpha_meets_bound(rewards: list[float], bound: float) -> None:
    x = np.array(rewards)
    a = solve_alpha(x, bound)
    if x.mean() >= bound:
        assert a is None
        return
    assert a is not None and a > 0 and math.isfinite(a)
    assert abs(mean_squashed(x, a) - bound) < 1e-9


@settings(max_examples=100, deadline=None)
@given(value=unit_neg, n=st.integers(1, 300), bound=bounds)
def test_solve_alpha_degenerate_constant_windows(value: float, n: int, bound: float) -> None:
    assume(abs(value - bound) > 1e-6)
    a = solve_alpha(np.full(n, value), bound)
    if value >= bound:
        assert a is None
    else:
        assert a is not None
        # Closed form check: f_a(c) = r_b.
        assert float(squash(value, a)) == pytest.approx(bound, abs=1e-9)


# ---------------------------------------------------------------------- the teacher
def high_reward(task: np.ndarray) -> float:
    """Normalised reward in [0.7, 1]: shifted mean >= -0.3 > r_b, so regularisation stays off."""
    return 0.7 + 0.3 * float(np.exp(-6.0 * np.sum((task - 0.6) ** 2)))


def run_pair(a: ALPGMM, b: ALPGMM, n: int) -> tuple[np.ndarray, np.ndarray]:
    ta, tb = np.empty((n, a.task_space.dim)), np.empty((n, b.task_space.dim))
    for i in range(n):
        ta[i], tb[i] = a.sample(), b.sample()
        a.update(ta[i], high_reward(ta[i]))
        b.update(tb[i], high_reward(tb[i]))
    return ta, tb


@pytest.mark.parametrize("bound", [-0.4, -0.9])
def test_spalp_without_regularisation_is_alpgmm_bit_for_bit(bound: float) -> None:
    space = TaskSpace.unit(2)
    alp = ALPGMM(space, fit_rate=50, reward_range=(0.0, 1.0), seed=9)
    sp = SPALP(space, fit_rate=50, reward_range=(0.0, 1.0), reward_bound=bound, seed=9)
    ta, tb = run_pair(alp, sp, 1000)
    np.testing.assert_array_equal(ta, tb)
    assert len(sp.fits_) == 20
    assert all(f["regularized"] == 0.0 and f["alpha"] == math.inf for f in sp.fits_)
    assert sp.alpha_ == math.inf and not sp.regularized_ and math.isnan(sp.last_alpha_)
    for fa, fs in zip(alp.fits_, sp.fits_, strict=True):
        assert fs["k"] == fa["k"] and fs["mean_alp"] == fa["mean_alp"]
    np.testing.assert_array_equal(alp.gmm_.means, sp.gmm_.means)


def test_spalp_without_regularisation_is_alpgmm_raw_units() -> None:
    space = TaskSpace([0.0, 0.0], [3.0, 6.0])
    kw = {"fit_rate": 60, "bootstrap": 90, "reward_range": (0.0, 1.0), "normalize_tasks": False}
    ta, tb = run_pair(ALPGMM(space, seed=2, **kw), SPALP(space, seed=2, **kw), 400)
    np.testing.assert_array_equal(ta, tb)


def phase_reward(episode: int) -> float:
    """Normalised rewards: 0.1 for episodes 0-99, 0.9 for 100-199, 0.1 again afterwards."""
    return 0.9 if 100 <= episode < 200 else 0.1


def test_alpha_switches_on_off_and_keeps_last_alpha() -> None:
    t = SPALP(TaskSpace.unit(2), fit_rate=50, reward_range=(0.0, 1.0), reward_bound=-0.4, seed=1)
    rng = np.random.default_rng(0)
    expected_alpha = solve_alpha(np.full(50, -0.9), -0.4)
    assert expected_alpha is not None
    states = []
    for i in range(250):
        x = t.sample()
        # A little noise so the ALP column is not constant.
        t.update(x, phase_reward(i) + 0.01 * rng.random())
        if (i + 1) % 50 == 0:
            states.append((t.regularized_, t.alpha_, t.last_alpha_))
    on1, on2, off1, off2, on3 = states
    assert on1[0] and on2[0] and not off1[0] and not off2[0] and on3[0]
    # The noise moves the window mean a little away from -0.9, hence alpha a little too.
    assert on1[1] == pytest.approx(expected_alpha, rel=1e-2)
    assert on1[1] == solve_alpha(t.history_.rewards[:50] - 1.0, -0.4)
    assert off1[1] == math.inf and off2[1] == math.inf
    assert off1[2] == on2[1] and off2[2] == on2[1]  # last alpha kept while off
    assert on3[1] == t.alpha_ == t.last_alpha_

    recs = t.fits_
    assert [r["episode"] for r in recs] == [50.0, 100.0, 150.0, 200.0, 250.0]
    assert [r["regularized"] for r in recs] == [1.0, 1.0, 0.0, 0.0, 1.0]
    assert recs[2]["alpha"] == math.inf and recs[0]["alpha"] == on1[1]
    h = t.history_
    for r in recs:
        e = int(r["episode"])
        window = h.rewards[e - 50 : e] - 1.0
        assert r["mean_reward"] == pytest.approx(window.mean(), rel=1e-14)
        assert set(r) == {
            "episode", "k", "mean_alp", "criterion", "alpha", "regularized", "mean_reward"
        }
    # Each solved alpha meets the bound on its window.
    for r in recs:
        if r["regularized"]:
            e = int(r["episode"])
            assert mean_squashed(h.rewards[e - 50 : e] - 1.0, r["alpha"]) == pytest.approx(
                -0.4, abs=1e-9
            )


def test_window_alps_recomputed_with_current_alpha() -> None:
    t = SPALP(TaskSpace.unit(2), fit_rate=50, reward_range=(0.0, 1.0), reward_bound=-0.4, seed=4)
    rng = np.random.default_rng(2)
    for _ in range(100):
        x = t.sample()
        t.update(x, 0.3 * rng.random())  # mean shifted reward ~ -0.85: regularised
    assert t.regularized_
    a = t.alpha_
    h = t.history_
    r, r_nn = h.rewards[50:100], h.nn_rewards[50:100]
    expected = np.abs(a * np.expm1((r - 1.0) / a) - a * np.expm1((r_nn - 1.0) / a))
    np.testing.assert_allclose(t.window_alps(), expected, rtol=1e-12, atol=1e-15)
    assert t.fits_[-1]["mean_alp"] == pytest.approx(expected.mean(), rel=1e-12)
    # Squashing shrinks differences (f_a is 1-Lipschitz on [-1, 0]): ALPs never grow.
    assert np.all(t.window_alps() <= np.abs(r - r_nn) + 1e-15)


def test_spalp_normalises_and_clips_rewards_once() -> None:
    t = SPALP(TaskSpace.unit(1), fit_rate=10**6, reward_range=(-150.0, 350.0), seed=0)
    t.update([0.2], 100.0)
    with pytest.warns(RuntimeWarning, match="clipped"):
        t.update([0.2], 1000.0)
    np.testing.assert_array_equal(t.history_.rewards, [0.5, 1.0])
    t_err = SPALP(TaskSpace.unit(1), reward_range=(0.0, 1.0), out_of_range="error", seed=0)
    with pytest.raises(ValueError, match="outside reward_range"):
        t_err.update([0.2], 1.5)


def test_spalp_metrics() -> None:
    t = SPALP(TaskSpace.unit(2), fit_rate=50, reward_range=(0.0, 1.0), seed=0)
    m0 = t.metrics()
    assert m0["alpha"] == math.inf and m0["regularized"] == 0.0 and m0["n_fits"] == 0.0
    for _ in range(50):
        x = t.sample()
        t.update(x, 0.05)
    m = t.metrics()
    assert set(m) >= {
        "n_episodes", "n_fits", "k", "mean_alp", "random_share", "mean_reward", "alpha",
        "regularized",
    }
    assert m["regularized"] == 1.0 and m["alpha"] == t.alpha_ and math.isfinite(m["alpha"])
    assert m["n_fits"] == 1.0 and m["mean_reward"] == pytest.approx(0.05)
    assert all(isinstance(v, float) for v in m.values())


@pytest.mark.parametrize("bound", [0.0, -1.0, 0.3, -1.5, "x", math.nan])
def test_spalp_bad_reward_bound(bound: object) -> None:
    with pytest.raises(ValueError, match="reward_bound must be"):
        SPALP(TaskSpace.unit(2), reward_range=(0.0, 1.0), reward_bound=bound)


def test_spalp_needs_reward_range() -> None:
    with pytest.raises(ValueError, match="SPALP needs reward_range"):
        SPALP(TaskSpace.unit(2), reward_range=None)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="reward_range"):
        SPALP(TaskSpace.unit(2))  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="bad options for teacher 'spalp'"):
        make("spalp", TaskSpace.unit(2))


def test_spalp_passes_alpgmm_options() -> None:
    t = SPALP(
        TaskSpace.unit(2), reward_range=(0.0, 1.0), reward_bound=-0.1, fit_rate=80, bootstrap=20
    )
    assert (t.fit_rate, t.bootstrap, t.reward_bound) == (80, 20, -0.1)
    with pytest.raises(ValueError, match="fit_rate must be a positive integer"):
        SPALP(TaskSpace.unit(2), reward_range=(0.0, 1.0), fit_rate=0)
