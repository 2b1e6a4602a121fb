"""Tests of the Covar-GMM baseline: fit rows and schedule, progress by hand, sampling, behaviour,
determinism, bit-exact state round trips, state validation and hostile rewards."""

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

import spalp.teachers.covar_gmm as covar_module
from _helpers import assert_edit_refused, assert_same_state, flip_member_bit, members
from _helpers import edit_array as _arr
from _helpers import put_value as _put
from spalp import TaskSpace
from spalp.teachers import CovarGMM, Teacher, TeacherStateError, get_class, make
from spalp.teachers._gmm import Mixture

SPACE = TaskSpace([0.0, -1.0], [2.0, 3.0], names=["height", "gap"])
FAST = {"fit_rate": 50, "k_range": (1, 4)}
Reward = Callable[[np.ndarray, int], float]


def rising_left(task: np.ndarray, episode: int) -> float:
    """Reward rising with time where the first (unit) coordinate is below 0.3, flat elsewhere."""
    return min(1.0, episode / 4000.0) if task[0] < 0.3 else 0.5


def play(teacher: Teacher, n: int, reward: Reward = rising_left, start: int = 0) -> np.ndarray:
    tasks = np.empty((n, teacher.task_space.dim))
    for i in range(n):
        tasks[i] = teacher.sample()
        teacher.update(tasks[i], reward(teacher.task_space.to_unit(tasks[i]), start + i))
    return tasks


def fixed_mixture(lp: list[float], d: int = 2) -> Mixture:
    """A mixture over ``[task (d), time, reward]`` whose components' (time, reward) covariances
    are ``lp``; component j is centred on task ``(0.1 + 0.2 j, 0.5, ...)``."""
    k = len(lp)
    means = np.zeros((k, d + 2))
    means[:, 0] = 0.1 + 0.2 * np.arange(k)
    means[:, 1:d] = 0.5
    covs = np.stack([np.eye(d + 2) * 1e-4 for _ in range(k)])
    covs[:, d, d + 1] = covs[:, d + 1, d] = np.array(lp) * 1e-5
    scores = np.array([[float(k), -1.0]])
    return Mixture(np.full(k, 1.0 / k), means, covs, "aic", scores, -1.0)


# ---------------------------------------------------------------------- fits
def test_defaults_are_the_originals() -> None:
    t = CovarGMM(SPACE)
    assert (t.fit_rate, t.first_fit_at, t.random_task_ratio, t.k_range) == (250, 250, 0.2, (2, 10))
    assert not t.absolute_lp and (t.n_init, t.max_iter, t.tol, t.reg_covar) == (1, 100, 1e-3, 1e-6)
    assert get_class("covargmm") is CovarGMM and make("covar_gmm", SPACE).name == "covar-gmm"


def test_fit_rows_are_task_time_reward_of_the_block(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[tuple[np.ndarray, list[int]]] = []

    def capture(X: np.ndarray, ks: range, **kw: Any) -> Mixture:
        seen.append((X.copy(), list(ks)))
        assert kw["criterion"] == "aic" and kw["covariance_type"] == "full"
        return fixed_mixture([1.0, 2.0])

    monkeypatch.setattr(covar_module, "fit_best_mixture", capture)
    t = CovarGMM(SPACE, fit_rate=40, k_range=(2, 5), seed=0)
    tasks = play(t, 80)
    assert len(seen) == 2 and seen[0][1] == [2, 3, 4, 5]
    for block, (X, _) in enumerate(seen):
        rows = slice(40 * block, 40 * block + 40)
        np.testing.assert_array_equal(X[:, :2], SPACE.to_unit(tasks[rows]))
        np.testing.assert_array_equal(X[:, 2], np.arange(40) / 40)  # (k mod F) / F
        units = SPACE.to_unit(tasks[rows])
        expected = [rising_left(u, 40 * block + i) for i, u in enumerate(units)]
        np.testing.assert_array_equal(X[:, 3], expected)


@pytest.mark.parametrize(
    ("bootstrap", "fits"), [(None, [100, 200, 300]), (0, [100, 200, 300]), (250, [300]),
                            (300, [300]), (30, [100, 200, 300])],
)  # fmt: skip
def test_fit_schedule(bootstrap: int | None, fits: list[int]) -> None:
    t = CovarGMM(SPACE, fit_rate=100, k_range=(1, 2), bootstrap=bootstrap, seed=0)
    play(t, 350)
    assert [int(f["episode"]) for f in t.fits_] == fits and t.first_fit_at == fits[0]


def test_uniform_until_the_first_mixture_then_random_share() -> None:
    t = CovarGMM(SPACE, fit_rate=200, k_range=(1, 3), seed=1)
    play(t, 199)
    assert t.n_gmm_samples_ == 0 and t.gmm_ is None
    play(t, 2001, start=199)
    share = t.metrics()["random_share"]
    assert t.gmm_ is not None and 0.25 < share < 0.4  # 200 uniform, then 20 % of 1800


def test_progress_is_the_time_reward_covariance(monkeypatch: pytest.MonkeyPatch) -> None:
    mixture = fixed_mixture([-3.0, 0.0, 1.0, 3.0])
    monkeypatch.setattr(covar_module, "fit_best_mixture", lambda *a, **k: mixture)
    for absolute, expected in ((False, [0.0, 0.0, 0.25, 0.75]), (True, [3 / 7, 0.0, 1 / 7, 3 / 7])):
        t = CovarGMM(TaskSpace.unit(2), fit_rate=10, random_task_ratio=0.0, absolute_lp=absolute,
                     seed=0)  # fmt: skip
        play(t, 10)
        np.testing.assert_array_equal(t.progress(), mixture.covariances[:, 2, 3])
        tasks = np.array([t.sample() for _ in range(4000)])
        chosen = np.rint((tasks[:, 0] - 0.1) / 0.2).astype(int)
        shares = np.bincount(chosen, minlength=4) / len(tasks)
        np.testing.assert_allclose(shares, expected, atol=0.03)


def test_no_progress_anywhere_picks_components_uniformly(monkeypatch) -> None:
    mixture = fixed_mixture([-1.0, -2.0])
    monkeypatch.setattr(covar_module, "fit_best_mixture", lambda *a, **k: mixture)
    t = CovarGMM(TaskSpace.unit(2), fit_rate=10, random_task_ratio=0.0, seed=0)
    play(t, 10)
    tasks = np.array([t.sample() for _ in range(2000)])
    assert abs((tasks[:, 0] < 0.2).mean() - 0.5) < 0.05


def test_samples_concentrate_where_reward_rises_with_time() -> None:
    t = CovarGMM(TaskSpace.unit(2), seed=0)
    tasks = play(t, 5000)
    late = tasks[2500:]
    assert len(t.fits_) == 20 and all(f["k"] >= 2 for f in t.fits_)
    assert (late[:, 0] < 0.3).mean() > 0.5  # uniform sampling gives 0.3


def test_failed_fit_keeps_the_previous_mixture(monkeypatch: pytest.MonkeyPatch) -> None:
    t = CovarGMM(SPACE, seed=0, **FAST)
    play(t, 50)
    mixture = t.gmm_
    monkeypatch.setattr(covar_module, "fit_best_mixture", lambda *a, **k: None)
    with pytest.warns(RuntimeWarning, match="keeps its previous mixture"):
        play(t, 50, start=50)
    assert t.gmm_ is mixture and t.fits_[-1]["k"] == 0 and math.isnan(t.fits_[-1]["criterion"])
    fresh = CovarGMM(SPACE, seed=0, **FAST)
    fresh.load_state_dict(t.state_dict())
    assert_same_state(t, fresh)


def test_sklearn_backend_fits() -> None:
    t = CovarGMM(SPACE, gmm_backend="sklearn", seed=0, **FAST)
    play(t, 60)
    assert t.gmm_ is not None and t.gmm_.k in range(1, 5)


# ---------------------------------------------------------------------- determinism and state
@pytest.mark.parametrize("seed", [0, 9])
def test_same_seed_same_stream(seed: int) -> None:
    a, b = CovarGMM(SPACE, seed=seed, **FAST), CovarGMM(SPACE, seed=seed, **FAST)
    np.testing.assert_array_equal(play(a, 230), play(b, 230))
    assert_same_state(a, b)
    c = CovarGMM(SPACE, seed=seed + 1, **FAST)
    assert not np.array_equal(play(c, 10), play(CovarGMM(SPACE, seed=seed, **FAST), 10))


def test_seed_none_works() -> None:
    tasks = play(CovarGMM(SPACE, seed=None, **FAST), 120)
    assert ((tasks >= SPACE.low) & (tasks <= SPACE.high)).all()


@pytest.mark.parametrize("at", [0, 30, 49, 50, 51, 175])
@pytest.mark.parametrize("options", [{}, {"normalize_tasks": False, "reward_range": (0, 2)}])
def test_round_trip_continues_bit_for_bit(at: int, options: dict, tmp_path: Path) -> None:
    # 49 = just before the first fit, 50 = the first fit.
    t = CovarGMM(SPACE, seed=3, **FAST, **options)
    play(t, at)
    loaded = Teacher.load(t.save(tmp_path / "covar"))
    via_dict = CovarGMM(SPACE, seed=3, **FAST, **options)
    via_dict.load_state_dict(t.state_dict())
    assert_same_state(t, loaded)
    future = play(t, 160, start=at)
    np.testing.assert_array_equal(future, play(loaded, 160, start=at))
    np.testing.assert_array_equal(future, play(via_dict, 160, start=at))
    assert_same_state(t, loaded)
    assert t.metrics() == loaded.metrics()


class Boom(Exception):
    """Raised by a sabotaged fit."""


@pytest.mark.parametrize("error", [Boom, KeyboardInterrupt, MemoryError])
def test_update_raising_in_the_fit_changes_nothing(error: type[BaseException], monkeypatch) -> None:
    t, twin = CovarGMM(SPACE, seed=2, **FAST), CovarGMM(SPACE, seed=2, **FAST)
    play(t, 99)
    play(twin, 99)
    task = t.sample()
    twin.sample()
    before = t.state_dict()

    def sabotaged(*args: object, **kwargs: object) -> None:
        raise error("sabotage")

    with monkeypatch.context() as patch:
        patch.setattr(covar_module, "fit_best_mixture", sabotaged)
        with pytest.raises(error):
            t.update(task, 0.4)  # episode 100: a fit
    assert json.dumps(before["meta"]) == json.dumps(t.state_dict()["meta"])
    t.update(task, 0.4)
    twin.update(task, 0.4)
    assert_same_state(t, twin)
    np.testing.assert_array_equal(play(t, 60, start=100), play(twin, 60, start=100))


# ---------------------------------------------------------------------- bad values
@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"fit_rate": 0}, "fit_rate"),
        ({"fit_rate": 10.0}, "fit_rate"),
        ({"bootstrap": -1}, "bootstrap"),
        ({"random_task_ratio": 1.5}, "random_task_ratio"),
        ({"k_range": (3, 2)}, "k_range"),
        ({"k_range": (0, 2)}, "k_range"),
        ({"fit_rate": 3, "k_range": (4, 6)}, "starts above fit_rate = 3"),
        ({"absolute_lp": 1}, "absolute_lp"),
        ({"gmm_backend": "torch"}, "gmm_backend"),
        ({"n_init": 2}, "n_init"),
        ({"max_iter": 0}, "max_iter"),
        ({"tol": 0.0}, "tol"),
        ({"reg_covar": -1.0}, "reg_covar"),
        ({"normalize_tasks": "no"}, "normalize_tasks"),
        ({"reward_range": (0.0, math.inf)}, "reward_range"),
    ],
)
def test_bad_parameters_are_refused(options: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CovarGMM(SPACE, **options)


def test_raw_task_bounds_too_large_are_refused() -> None:
    with pytest.raises(ValueError, match="normalize_tasks=False"):
        CovarGMM(TaskSpace([0.0], [1e200]), normalize_tasks=False)


@pytest.mark.parametrize(
    ("task", "reward"),
    [([2.5, 0.0], 0.1), ([1.0, math.nan], 0.1), ([1.0, 0.0, 0.0], 0.1), ([1.0, 0.0], -math.inf),
     ([1.0, 0.0], None), (None, 0.1)],
)  # fmt: skip
def test_bad_inputs_are_refused_and_change_nothing(task: object, reward: object) -> None:
    t = CovarGMM(SPACE, seed=0, **FAST)
    play(t, 60)
    before = t.state_dict()
    with pytest.raises(ValueError):
        t.update(task, reward)
    assert_same_state_dict(before, t.state_dict())


def assert_same_state_dict(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert json.dumps(a["meta"], sort_keys=True) == json.dumps(b["meta"], sort_keys=True)
    assert all(a["arrays"][k].tobytes() == b["arrays"][k].tobytes() for k in a["arrays"])


# ---------------------------------------------------------------------- hostile rewards
HOSTILE = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([1.7e308, -1.7e308, 5e-324, -0.0, 1e300, -1e300]),
)


@settings(max_examples=30, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
@given(rewards=st.lists(HOSTILE, min_size=1, max_size=60), raw=st.booleans())
def test_any_finite_rewards_give_tasks_in_bounds(rewards: list[float], raw: bool) -> None:
    t = CovarGMM(SPACE, seed=1, fit_rate=12, k_range=(1, 3), normalize_tasks=not raw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # fits that keep the previous mixture
        for r in rewards:
            task = t.sample()
            assert np.isfinite(task).all() and ((task >= SPACE.low) & (task <= SPACE.high)).all()
            t.update(task, r)
    fresh = CovarGMM(SPACE, **t.get_params())
    fresh.load_state_dict(t.state_dict())
    np.testing.assert_array_equal([t.sample() for _ in range(20)],
                                  [fresh.sample() for _ in range(20)])  # fmt: skip


def test_huge_rewards_are_fitted_scaled() -> None:
    t = CovarGMM(TaskSpace.unit(1), fit_rate=60, k_range=(1, 3), seed=0)
    play(t, 60, lambda x, i: 1e300 * i * float(x[0] < 0.5))
    assert t.gmm_ is not None and np.isfinite(t.gmm_.covariances).all()
    assert np.abs(t.gmm_.means[:, -1]).max() <= 2.0**covar_module.REWARD_FIT_EXPONENT
    assert t.progress().max() > 0


# ---------------------------------------------------------------------- state validation
def saved(tmp_path: Path) -> Path:
    t = CovarGMM(SPACE, seed=5, **FAST)
    play(t, 120)
    return t.save(tmp_path / "covar.npz")


def _meta(*path: str, value: Any) -> Callable[..., None]:
    def edit(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        target = meta
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return edit


EDITS = [
    ("block short", _arr("block_tasks", lambda a: a[:-1]), "'block_rewards' must have shape"),
    ("block outside", _arr("block_tasks", _put((0, 0), 1.5)), "outside the unit cube"),
    ("block NaN", _arr("block_rewards", _put(0, math.nan)), "'block_rewards' must be finite"),
    ("block count", lambda m, a: m.update(n_episodes=125), "n_episodes mod fit_rate"),
    ("fits missing", _arr("fits", lambda a: a[:-1]), "'fits' has 1 records"),
    ("fits k", _arr("fits", _put((0, 1), 7.0)), "out of range"),
    ("fits criterion", _arr("fits", _put((1, 2), math.nan)), "NaN"),
    ("fits lp", _arr("fits", _put((1, 3), -1.0)), "max_lp"),
    ("fits last", _arr("fits", _put((1, 2), 5.0)), "not the saved mixture"),
    ("weights", _arr("gmm_weights", lambda w: w * 2.0), "unusable"),
    ("means shape", _arr("gmm_means", lambda m: m[:, :-1]), "'gmm_means' must have shape"),
    ("means far", _arr("gmm_means", _put((0, 0), 1e9)), "task means"),
    ("covariance", _arr("gmm_covariances", _put((0, 0, 0), -1.0)), "positive definite"),
    ("scores", _arr("gmm_scores", _put((0, 0), 99.0)), "outside k_range"),
    ("no scores", lambda m, a: a.pop("gmm_scores"), "has_gmm"),
    ("has_gmm", _meta("scalars", "has_gmm", value=False), "has_gmm"),
    ("log-likelihood", _meta("scalars", "gmm_log_likelihood", value="x"), "gmm_log_likelihood"),
    ("counter", _meta("scalars", "n_gmm_samples", value=-2), "n_gmm_samples"),
    ("extra", lambda m, a: a.update(extra=np.zeros(1)), "unexpected arrays"),
    ("params", _meta("params", "fit_rate", value=40), "'block_tasks'|'fits'"),
]


@pytest.mark.parametrize(("edit", "match"), [e[1:] for e in EDITS], ids=[e[0] for e in EDITS])
def test_inconsistent_states_are_refused(edit: Callable[..., None], match: str,
                                         tmp_path: Path) -> None:  # fmt: skip
    used = CovarGMM(SPACE, seed=5, **FAST)
    play(used, 70)
    assert_edit_refused(saved(tmp_path), edit, match, used)


def test_fuzzed_state_files_load_consistently_or_raise(tmp_path: Path) -> None:
    path = saved(tmp_path)
    content = members(path.read_bytes())
    rng = np.random.default_rng(4)
    target, loaded = tmp_path / "fuzzed.npz", 0
    for _ in range(200):
        target.write_bytes(flip_member_bit(content, rng))
        try:
            teacher = Teacher.load(target)
        except TeacherStateError:
            continue
        loaded += 1
        twin = CovarGMM(SPACE, **teacher.get_params())
        twin.load_state_dict(teacher.state_dict())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            for _ in range(60):
                task = teacher.sample()
                assert ((task >= SPACE.low) & (task <= SPACE.high)).all()
                np.testing.assert_array_equal(task, twin.sample())
                teacher.update(task, 0.5)
                twin.update(task, 0.5)
    assert loaded < 200
