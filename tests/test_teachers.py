"""Tests of the teachers shared logic: ALP, reward normalisation, criteria, fit schedule, sampling,
determinism, bad inputs, behaviour on a learnable region, and the registry.

SPALP-specific formulas are in ``test_spalp.py``, state files in ``test_teacher_state.py``.
"""

from __future__ import annotations

import math
import random
import warnings
from collections.abc import Callable

import numpy as np
import pytest

from spalp import TaskSpace
from spalp.teachers import (
    ALPGMM,
    SPALP,
    RandomTeacher,
    Teacher,
    available,
    get_class,
    make,
)
from spalp.teachers._gmm import Mixture, criterion_value, fit_best_mixture, n_parameters
from spalp.teachers._history import MIN_NEIGHBOURS, TIE_RULES, EpisodeHistory, exact_sq_dist

RewardFn = Callable[[np.ndarray, int], float]

# A teacher that never fits: its fit window (``fit_rate``) then spans the whole history.
NO_FIT = 10**7


def bump(task: np.ndarray, episode: int) -> float:
    """A smooth reward in [0, 1] of a unit-cube task (no episode dependence)."""
    return float(np.exp(-8.0 * np.sum((np.asarray(task) - 0.3) ** 2)))


def run(teacher: Teacher, n: int, reward: RewardFn = bump) -> np.ndarray:
    """Run ``n`` sample/update episodes; return the (n, d) tasks."""
    tasks = np.empty((n, teacher.task_space.dim))
    for i in range(n):
        x = teacher.sample()
        tasks[i] = x
        teacher.update(x, reward(teacher.task_space.to_unit(x), i))
    return tasks


def brute_force_nn_rewards(
    tasks: np.ndarray, rewards: np.ndarray, max_history: int | None = None
) -> np.ndarray:
    """Reward of each episode's nearest strictly earlier task (own reward below 6 neighbours)."""
    n = len(tasks)
    out = rewards.copy()
    for i in range(n):
        start = 0 if max_history is None else max(0, i - max_history)
        if i - start < MIN_NEIGHBOURS:
            continue
        d2 = ((tasks[start:i] - tasks[i]) ** 2).sum(axis=1)
        out[i] = rewards[start + int(np.argmin(d2))]
    return out


def feed(teacher: Teacher, tasks: np.ndarray, rewards: np.ndarray) -> None:
    for x, r in zip(tasks, rewards, strict=True):
        teacher.update(x, float(r))


# ---------------------------------------------------------------------- ALP
def test_min_neighbours_is_six() -> None:
    # "With 5 or fewer earlier episodes, ALP = 0": the 7th episode (6 earlier) is the first ALP.
    assert MIN_NEIGHBOURS == 6


def test_alp_zero_with_at_most_five_earlier_episodes() -> None:
    t = ALPGMM(TaskSpace.unit(2), fit_rate=NO_FIT, seed=0)
    rng = np.random.default_rng(1)
    tasks = rng.random((8, 2))
    rewards = np.array([0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.5, 0.25])
    feed(t, tasks, rewards)
    alps = t.window_alps()
    np.testing.assert_array_equal(alps[:6], 0.0)
    expected = brute_force_nn_rewards(tasks, rewards)
    np.testing.assert_array_equal(alps[6:], np.abs(rewards[6:] - expected[6:]))


def test_alp_nearest_earlier_neighbour_by_hand() -> None:
    t = ALPGMM(TaskSpace.unit(1), fit_rate=NO_FIT, seed=0)
    tasks = np.array([[0.0], [0.2], [0.4], [0.6], [0.8], [1.0], [0.43], [0.41]])
    rewards = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.9, 0.0])
    feed(t, tasks, rewards)
    # Episode 6 (0.43) -> nearest earlier 0.4 (reward 0.3): ALP 0.6.
    # Episode 7 (0.41) -> nearest earlier 0.40 (0.01 away, beats 0.43): ALP 0.3.
    np.testing.assert_allclose(t.window_alps()[6:], [0.6, 0.3], rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("n", "dim", "max_history"),
    [(400, 2, None), (2600, 2, None), (2600, 3, None), (600, 2, 100), (300, 2, 3)],
)
def test_alp_matches_brute_force(n: int, dim: int, max_history: int | None) -> None:
    # n > 512 exercises the forest of k-d trees over blocks of 512 plus brute force over the rest.
    rng = np.random.default_rng(n + dim)
    tasks = rng.random((n, dim))
    rewards = rng.random(n)
    t = ALPGMM(TaskSpace.unit(dim), fit_rate=NO_FIT, max_history=max_history, seed=0)
    feed(t, tasks, rewards)
    expected = brute_force_nn_rewards(tasks, rewards, max_history)
    np.testing.assert_array_equal(t.history_.nn_rewards, expected)
    np.testing.assert_array_equal(t.window_alps(), np.abs(rewards - expected))


def brute_force_nearest(
    tasks: np.ndarray, max_history: int | None = None, ties: str = "latest"
) -> np.ndarray:
    """Index of each episode's nearest earlier task by ``exact_sq_dist``, ties by ``ties``."""
    out = np.full(len(tasks), -1)
    for i in range(len(tasks)):
        start = 0 if max_history is None else max(0, i - max_history)
        if i - start >= MIN_NEIGHBOURS:
            d2 = exact_sq_dist(tasks[start:i], tasks[i])
            tied = np.flatnonzero(d2 == d2.min())
            out[i] = start + int(tied[-1] if ties == "latest" else tied[0])
    return out


def tie_heavy_tasks(kind: str, n: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    if kind == "uniform":
        return rng.random((n, dim))
    if kind == "clipped":  # like clipped Gaussian samples: many exact duplicates at the corners
        return np.clip(rng.normal(0.5, 0.7, (n, dim)), 0.0, 1.0)
    return np.round(rng.random((n, dim)) * 4.0) / 4.0  # a lattice: equidistant points everywhere


@pytest.mark.parametrize("kind", ["uniform", "clipped", "lattice"])
@pytest.mark.parametrize(("block", "max_history"), [(2, None), (8, None), (512, None), (8, 40)])
@pytest.mark.parametrize("dim", [1, 3])
@pytest.mark.parametrize("ties", ["latest", "earliest"])
def test_history_exact_nearest_with_ties(
    kind: str, block: int, max_history: int | None, dim: int, ties: str
) -> None:
    # Exact, ties by the rule, whatever the forest looks like and whenever lookups run.
    rng = np.random.default_rng(block + dim)
    tasks = tie_heavy_tasks(kind, 1300, dim, rng)
    rewards = rng.random(len(tasks))
    history = EpisodeHistory(dim, block=block, max_history=max_history, ties=ties)
    for task, reward in zip(tasks, rewards, strict=True):
        history.add(task, reward)
        if rng.random() < 0.02:
            history.resolve()
    expected = brute_force_nearest(tasks, max_history, ties)
    np.testing.assert_array_equal(history.nearest_indices(), expected)
    if kind != "uniform":
        other = brute_force_nearest(tasks, max_history, TIE_RULES[ties == TIE_RULES[0]])
        assert not np.array_equal(expected, other)  # the data do exercise the tie rule
    has = expected >= 0
    np.testing.assert_array_equal(
        history.nn_rewards, np.where(has, rewards[np.maximum(expected, 0)], rewards)
    )


def repeated_tasks(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """2-D tasks dominated by exact repeats (the case that once made lookups quadratic)."""
    if kind == "one task":
        return np.full((n, 2), 0.5)
    corners = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0], [0.5, 0.5]])
    tasks = rng.random((n, 2))
    if kind == "corners":  # repeated corners mixed with sampled tasks, corners equidistant
        repeat = rng.random(n) < 0.7
        tasks[repeat] = corners[rng.integers(0, len(corners), repeat.sum())]
        return tasks
    # Signed zeros (same distances as 0.0) and steps whose squares underflow to 0: ties that
    # equal-value grouping alone does not see.
    tasks = rng.integers(0, 3, (n, 2)) * 1e-170
    tasks[rng.random((n, 2)) < 0.3] = -0.0
    return tasks


@pytest.mark.parametrize("kind", ["one task", "corners", "underflow"])
@pytest.mark.parametrize("block", [2, 5, 64, 512])
@pytest.mark.parametrize("ties", ["latest", "earliest"])
def test_history_exact_nearest_on_repeated_tasks(kind: str, block: int, ties: str) -> None:
    # Heavy ties inside one tree, across trees and between the trees and the newest block.
    rng = np.random.default_rng(block)
    tasks = repeated_tasks(kind, 1200, rng)
    history = EpisodeHistory(2, block=block, ties=ties)
    for task in tasks:
        history.add(task, 0.0)
        if rng.random() < 0.01:
            history.resolve()
    np.testing.assert_array_equal(history.nearest_indices(), brute_force_nearest(tasks, None, ties))


def test_history_truncate_forgets_the_last_episodes() -> None:
    rng = np.random.default_rng(5)
    tasks = rng.integers(0, 3, (300, 2)) / 2.0
    history = EpisodeHistory(2, block=8)
    for task in tasks:
        history.add(task, float(task.sum()))
    history.resolve()
    history.truncate(150)
    assert history.n == 150 and history.n_pending == 0
    for task in tasks[150:]:
        history.add(task, float(task.sum()))
    np.testing.assert_array_equal(history.nearest_indices(), brute_force_nearest(tasks))
    with pytest.raises(ValueError, match="cannot truncate a history of 300 episodes to 301"):
        history.truncate(301)


def test_history_lookups_are_deferred_and_order_free() -> None:
    rng = np.random.default_rng(3)
    tasks, rewards = rng.random((700, 2)), rng.random(700)
    eager, lazy = EpisodeHistory(2, block=64), EpisodeHistory(2, block=64)
    for task, reward in zip(tasks, rewards, strict=True):
        eager.add(task, reward)
        eager.resolve()
        lazy.add(task, reward)
    assert eager.n_pending == 0 and lazy.n_pending == 700
    np.testing.assert_array_equal(lazy.nn_rewards, eager.nn_rewards)
    assert lazy.n_pending == 0
    with pytest.raises(ValueError, match="block must be at least 2"):
        EpisodeHistory(2, block=1)
    with pytest.raises(ValueError, match="unknown ties rule 'first'; allowed: latest, earliest"):
        EpisodeHistory(2, ties="first")
    with pytest.raises(ValueError, match="unknown nn_ties 'first'"):
        ALPGMM(TaskSpace.unit(2), nn_ties="first")


def test_nn_ties_latest_by_default_on_duplicates() -> None:
    # Three visits of one corner: the third compares with the second (latest), not the first.
    tasks = np.vstack([np.random.default_rng(0).random((6, 2)) * 0.5, [[1.0, 1.0]] * 3])
    rewards = np.array([0.0] * 6 + [0.1, 0.6, 0.7])
    for ties, alp in (("latest", 0.1), ("earliest", 0.6)):
        t = ALPGMM(TaskSpace.unit(2), fit_rate=NO_FIT, nn_ties=ties, seed=0)
        feed(t, tasks, rewards)
        assert t.window_alps()[-1] == pytest.approx(alp)


def test_alp_neighbours_in_unit_cube_or_raw_units() -> None:
    space = TaskSpace([0.0, 0.0], [1.0, 100.0])
    rng = np.random.default_rng(7)
    tasks = space.sample_uniform(rng, size=300)
    rewards = rng.random(300)
    for normalize in (True, False):
        t = ALPGMM(space, fit_rate=NO_FIT, normalize_tasks=normalize, seed=0)
        feed(t, tasks, rewards)
        coords = space.to_unit(tasks) if normalize else tasks
        np.testing.assert_array_equal(
            t.history_.nn_rewards, brute_force_nn_rewards(coords, rewards)
        )
    # The two metrics do pick different neighbours on this stretched space.
    a = brute_force_nn_rewards(space.to_unit(tasks), rewards)
    b = brute_force_nn_rewards(tasks, rewards)
    assert not np.array_equal(a, b)


# ---------------------------------------------------------------------- reward normalisation
def test_reward_normalisation_and_clipping_warns_once() -> None:
    t = ALPGMM(TaskSpace.unit(1), fit_rate=NO_FIT, reward_range=(-150.0, 350.0), seed=0)
    t.update([0.5], 100.0)
    t.update([0.5], -150.0)
    t.update([0.5], 350.0)
    with pytest.warns(RuntimeWarning, match="outside reward_range"):
        t.update([0.5], 400.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a second clipped reward must not warn again
        t.update([0.5], -1000.0)
    np.testing.assert_array_equal(t.history_.rewards, [0.5, 0.0, 1.0, 1.0, 0.0])


def test_reward_out_of_range_error_leaves_teacher_unchanged() -> None:
    t = ALPGMM(
        TaskSpace.unit(1), fit_rate=NO_FIT, reward_range=(0.0, 10.0), out_of_range="error", seed=0
    )
    t.update([0.5], 5.0)
    with pytest.raises(ValueError, match=r"reward 10\.5 is outside reward_range \[0\.0, 10\.0\]"):
        t.update([0.5], 10.5)
    assert t.n_episodes_ == 1 and t.history_.n == 1
    np.testing.assert_array_equal(t.history_.rewards, [0.5])


def test_rewards_used_as_given_without_range() -> None:
    t = ALPGMM(TaskSpace.unit(1), fit_rate=NO_FIT, seed=0)
    t.update([0.5], 42.0)
    t.update([0.5], -3.0)
    np.testing.assert_array_equal(t.history_.rewards, [42.0, -3.0])


# ---------------------------------------------------------------------- criteria
def test_n_parameters_by_hand() -> None:
    # k=2 components in D=3: 6 means + 2*6 covariance entries + 1 free weight.
    assert n_parameters(2, 3) == 19
    assert n_parameters(10, 3, "full") == 30 + 60 + 9
    assert n_parameters(3, 2, "diag") == 6 + 6 + 2
    assert n_parameters(3, 2, "spherical") == 6 + 3 + 2
    assert n_parameters(3, 2, "tied") == 6 + 3 + 2


def test_criterion_values_by_hand() -> None:
    ll, n, k, dim = -100.0, 250, 2, 3
    assert criterion_value("aic", ll, n, k, dim) == pytest.approx(200.0 + 38.0, rel=1e-15)
    assert criterion_value("bic", ll, n, k, dim) == pytest.approx(
        200.0 + 19.0 * math.log(250.0), rel=1e-15
    )
    assert criterion_value("aicc", ll, n, k, dim) == pytest.approx(
        238.0 + 2.0 * 19.0 * 20.0 / (250.0 - 19.0 - 1.0), rel=1e-15
    )
    # Too few rows for the parameters: AICc is infinite.
    assert criterion_value("aicc", ll, 20, k, dim) == math.inf
    with pytest.raises(ValueError, match="unknown criterion 'foo'"):
        criterion_value("foo", ll, n, k, dim)


@pytest.mark.parametrize("cov_type", ["full", "diag", "spherical", "tied"])
def test_criteria_agree_with_sklearn(cov_type: str) -> None:
    from sklearn.mixture import GaussianMixture

    X = np.random.default_rng(0).random((120, 3))
    gm = GaussianMixture(3, covariance_type=cov_type, random_state=0).fit(X)
    ll = float(gm.score(X)) * len(X)
    assert n_parameters(3, 3, cov_type) == gm._n_parameters()
    assert criterion_value("aic", ll, 120, 3, 3, cov_type) == pytest.approx(gm.aic(X), rel=1e-12)
    assert criterion_value("bic", ll, 120, 3, 3, cov_type) == pytest.approx(gm.bic(X), rel=1e-12)


@pytest.mark.parametrize("backend", ["numpy", "sklearn"])
def test_fit_best_mixture_picks_lowest_criterion(backend: str) -> None:
    rng = np.random.default_rng(5)
    centres = np.array([[0.2, 0.2, 0.0], [0.8, 0.7, 0.5], [0.2, 0.8, 0.1]])
    X = np.concatenate([c + 0.03 * rng.standard_normal((80, 3)) for c in centres])
    m = fit_best_mixture(X, range(1, 6), seed=0, backend=backend)
    assert isinstance(m, Mixture)
    assert m.scores.shape == (5, 2)
    np.testing.assert_array_equal(m.scores[:, 0], [1, 2, 3, 4, 5])
    assert m.k == int(m.scores[np.argmin(m.scores[:, 1]), 0])
    assert m.k == 3
    assert m.means.shape == (3, 3) and m.covariances.shape == (3, 3, 3)
    # The stored score of the chosen k is its AIC from the stored log-likelihood.
    assert m.scores[:, 1].min() == pytest.approx(
        criterion_value("aic", m.log_likelihood, len(X), 3, 3), rel=1e-12
    )
    # Candidates with more components than rows are skipped; none left -> None.
    assert fit_best_mixture(X[:4], range(2, 11), seed=0, backend=backend).k <= 4
    assert fit_best_mixture(X[:1], range(2, 4), seed=0, backend=backend) is None


# ---------------------------------------------------------------------- fit schedule
def test_fit_schedule_default_bootstrap() -> None:
    t = ALPGMM(TaskSpace.unit(2), fit_rate=50, seed=0)
    assert t.first_fit_at == 50
    run(t, 49)
    assert t.fits_ == [] and t.gmm_ is None
    run(t, 1)
    assert [f["episode"] for f in t.fits_] == [50.0]
    assert t.gmm_ is not None
    run(t, 110)
    assert [f["episode"] for f in t.fits_] == [50.0, 100.0, 150.0]


def test_fit_schedule_separate_bootstrap() -> None:
    t = ALPGMM(TaskSpace.unit(2), fit_rate=50, bootstrap=80, seed=0)
    run(t, 79)
    assert t.fits_ == []
    run(t, 111)
    assert [f["episode"] for f in t.fits_] == [80.0, 130.0, 180.0]
    t2 = ALPGMM(TaskSpace.unit(2), fit_rate=50, bootstrap=20, seed=0)
    run(t2, 125)
    assert [f["episode"] for f in t2.fits_] == [20.0, 70.0, 120.0]


def test_bootstrap_is_uniform_then_gmm_sampling_starts() -> None:
    t = ALPGMM(TaskSpace.unit(2), fit_rate=50, random_ratio=0.2, seed=0)
    run(t, 50)
    assert t.n_random_samples_ == 50 and t.n_gmm_samples_ == 0
    run(t, 1000)
    share = t.n_random_samples_ / 1050
    assert 0.2 < share < 0.2 + 50 / 1050 + 0.05
    assert t.metrics()["random_share"] == pytest.approx(share)


def test_fit_record_and_fit_window() -> None:
    t = ALPGMM(TaskSpace.unit(2), fit_rate=50, seed=0)
    run(t, 100)
    rec = t.fits_[-1]
    assert set(rec) == {"episode", "k", "mean_alp", "criterion"}
    assert rec["k"] == t.gmm_.k and 2 <= rec["k"] <= 10
    h = t.history_
    window_alps = np.abs(h.rewards[50:] - h.nn_rewards[50:])
    assert rec["mean_alp"] == pytest.approx(window_alps.mean(), rel=1e-12)
    assert t.gmm_.scores.shape == (9, 2)
    np.testing.assert_array_equal(t.gmm_.scores[:, 0], np.arange(2, 11))
    assert rec["criterion"] == t.gmm_.scores[:, 1].min()


# ---------------------------------------------------------------------- sampling from a mixture
def hand_mixture(means: np.ndarray, alps: np.ndarray, sd: float, weights: np.ndarray) -> Mixture:
    k, d = means.shape
    full_means = np.column_stack([means, alps])
    covs = np.stack([np.eye(d + 1) * sd**2 for _ in range(k)])
    return Mixture(
        weights=weights,
        means=full_means,
        covariances=covs,
        criterion="aic",
        scores=np.zeros((1, 2)),
        log_likelihood=0.0,
    )


def set_mixture(t: ALPGMM, mixture: Mixture) -> None:
    t.gmm_ = mixture
    t._build_sampler()


def nearest_centre(tasks: np.ndarray, centres: np.ndarray) -> np.ndarray:
    return np.argmin(((tasks[:, None, :] - centres[None]) ** 2).sum(axis=2), axis=1)


def test_component_chosen_in_proportion_to_mean_alp() -> None:
    centres = np.array([[0.2, 0.2], [0.8, 0.2], [0.5, 0.8], [0.2, 0.8]])
    alps = np.array([0.1, 0.3, 0.6, -0.2])  # a negative mean ALP counts as 0
    weights = np.array([0.7, 0.1, 0.1, 0.1])  # mixture weights are NOT used
    t = ALPGMM(TaskSpace.unit(2), random_ratio=0.0, seed=3)
    set_mixture(t, hand_mixture(centres, alps, sd=0.01, weights=weights))
    n = 6000
    tasks = np.array([t.sample() for _ in range(n)])
    counts = np.bincount(nearest_centre(tasks, centres), minlength=4) / n
    np.testing.assert_allclose(counts, [0.1, 0.3, 0.6, 0.0], atol=0.025)
    assert counts[3] == 0.0
    assert t.n_gmm_samples_ == n and t.n_random_samples_ == 0


def test_component_uniform_when_no_progress() -> None:
    centres = np.array([[0.2, 0.2], [0.8, 0.8]])
    t = ALPGMM(TaskSpace.unit(2), random_ratio=0.0, seed=4)
    set_mixture(t, hand_mixture(centres, np.zeros(2), 0.01, np.array([0.9, 0.1])))
    tasks = np.array([t.sample() for _ in range(4000)])
    share = np.mean(nearest_centre(tasks, centres) == 0)
    assert abs(share - 0.5) < 0.04


def test_random_ratio_mixes_uniform_tasks() -> None:
    centre = np.array([[0.5, 0.5]])
    t = ALPGMM(TaskSpace.unit(2), random_ratio=0.3, seed=5)
    set_mixture(t, hand_mixture(centre, np.array([0.5]), 0.001, np.ones(1)))
    tasks = np.array([t.sample() for _ in range(5000)])
    far = np.abs(tasks - 0.5).max(axis=1) > 0.01  # uniform draws land there w.p. ~0.9996
    assert abs(far.mean() - 0.3) < 0.03


def test_samples_are_clipped_into_bounds() -> None:
    space = TaskSpace([0.0, 0.0], [3.0, 6.0])
    # Unit-cube working coordinates: a wide Gaussian at a corner.
    t = ALPGMM(space, random_ratio=0.0, seed=6)
    set_mixture(t, hand_mixture(np.array([[0.95, 0.95]]), np.array([0.5]), 0.3, np.ones(1)))
    tasks = np.array([t.sample() for _ in range(2000)])
    assert np.all(tasks >= space.low) and np.all(tasks <= space.high)
    on_edge = np.mean(tasks[:, 0] == 3.0)
    assert 0.3 < on_edge < 0.7  # clipped, not resampled: about half the draws
    for task in tasks[:100]:
        space.check(task)
    # Raw task units (normalize_tasks=False): the mixture lives in [0, 3] x [0, 6].
    t_raw = ALPGMM(space, random_ratio=0.0, normalize_tasks=False, seed=6)
    set_mixture(t_raw, hand_mixture(np.array([[2.9, 0.1]]), np.array([0.5]), 1.0, np.ones(1)))
    tasks = np.array([t_raw.sample() for _ in range(2000)])
    assert np.all(tasks >= space.low) and np.all(tasks <= space.high)
    assert np.mean(tasks[:, 0] == 3.0) > 0.3 and np.mean(tasks[:, 1] == 0.0) > 0.3


def test_sample_dtype_shape_bounds_all_teachers() -> None:
    space = TaskSpace([-1.0, 0.0, 10.0], [1.0, 0.5, 20.0])
    for t in all_teachers(space, seed=0):
        tasks = run(t, 150, lambda u, i: float(u[0]))
        assert tasks.dtype == np.float64 and tasks.shape == (150, 3)
        assert np.all(tasks >= space.low) and np.all(tasks <= space.high)


# ---------------------------------------------------------------------- determinism
def all_teachers(space: TaskSpace, seed: int | None, **kw: object) -> list[Teacher]:
    return [
        RandomTeacher(space, seed=seed),
        ALPGMM(space, fit_rate=50, seed=seed, **kw),
        SPALP(space, fit_rate=50, reward_range=(0.0, 1.0), seed=seed, **kw),
    ]


def streams(seed: int | None, n: int = 300, **kw: object) -> list[np.ndarray]:
    return [run(t, n) for t in all_teachers(TaskSpace.unit(2), seed, **kw)]


def test_same_seed_same_stream() -> None:
    for a, b in zip(streams(0), streams(0), strict=True):
        np.testing.assert_array_equal(a, b)


def test_same_seed_same_stream_sklearn_backend() -> None:
    for a, b in zip(
        streams(11, 160, gmm_backend="sklearn"), streams(11, 160, gmm_backend="sklearn"),
        strict=True,
    ):
        np.testing.assert_array_equal(a, b)


def test_different_seeds_differ() -> None:
    s0, s1, s_none = streams(0), streams(1), streams(None)
    for a, b, c in zip(s0, s1, s_none, strict=True):
        assert not np.array_equal(a, b)
        assert not np.array_equal(a, c)


def test_no_global_rng_touched() -> None:
    # The legacy global RNG is exactly what must stay untouched.
    np.random.seed(1234)  # noqa: NPY002
    random.seed(1234)
    np_state = np.random.get_state()  # noqa: NPY002
    py_state = random.getstate()
    streams(0, 120)
    streams(0, 120, gmm_backend="sklearn")
    after = np.random.get_state()  # noqa: NPY002
    assert random.getstate() == py_state
    assert np_state[0] == after[0] and np.array_equal(np_state[1], after[1])
    assert np_state[2:] == after[2:]


# ---------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize("reward", [np.nan, np.inf, -np.inf, "abc", None])
def test_bad_rewards_rejected(reward: object) -> None:
    for t in all_teachers(TaskSpace.unit(2), seed=0):
        with pytest.raises(ValueError, match="reward must be"):
            t.update([0.5, 0.5], reward)
        assert t.n_episodes_ == 0


@pytest.mark.parametrize(
    ("task", "match"),
    [
        ([0.5], r"shape \(2,\)"),
        ([[0.5, 0.5]], r"shape \(2,\)"),
        ([0.5, np.nan], "finite"),
        ([0.5, 1.5], r"outside the task space: dimension 1 \(x1\) is 1\.5, allowed \[0\.0, 1\.0\]"),
        ([-0.2, 0.5], r"dimension 0 \(x0\) is -0\.2"),
    ],
)
def test_bad_tasks_rejected(task: list, match: str) -> None:
    for t in all_teachers(TaskSpace.unit(2), seed=0):
        with pytest.raises(ValueError, match=match):
            t.update(task, 0.5)
        assert t.n_episodes_ == 0
        if isinstance(t, ALPGMM):
            assert t.history_.n == 0


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"fit_rate": 0}, "fit_rate must be a positive integer, got 0"),
        ({"fit_rate": 2.5}, "fit_rate must be a positive integer"),
        ({"bootstrap": 0}, "bootstrap must be a positive integer"),
        ({"random_ratio": 1.5}, r"random_ratio must be in \[0, 1\], got 1\.5"),
        ({"random_ratio": -0.1}, r"random_ratio must be in \[0, 1\]"),
        ({"k_range": (5, 2)}, r"k_range must satisfy 1 <= min <= max, got \(5, 2\)"),
        ({"k_range": (0, 3)}, "k_range must satisfy"),
        ({"k_range": 3}, "k_range must be a pair"),
        ({"criterion": "foo"}, "unknown criterion 'foo'; allowed: aic, bic, aicc"),
        ({"gmm_backend": "torch"}, "unknown gmm_backend 'torch'; allowed: numpy, sklearn"),
        ({"covariance_type": "full-ish"}, "unknown covariance_type"),
        ({"covariance_type": "diag"}, "gmm_backend='sklearn'"),
        ({"n_init": 3}, "gmm_backend='sklearn'"),
        ({"out_of_range": "ignore"}, "unknown out_of_range 'ignore'; allowed: clip, error"),
        ({"max_history": 0}, "max_history must be a positive integer"),
        ({"tol": 0.0}, "need tol > 0"),
        ({"reward_range": (1.0, 1.0)}, "reward_range needs finite low < high"),
        ({"reward_range": (0.0, np.inf)}, "reward_range needs finite low < high"),
        ({"reward_range": 5.0}, "reward_range must be a pair"),
        ({"seed": -1}, "seed must be None or a non-negative integer"),
        ({"seed": 1.5}, "seed must be None or a non-negative integer"),
        ({"seed": True}, "seed must be None or a non-negative integer"),
    ],
)
def test_bad_alpgmm_options(options: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ALPGMM(TaskSpace.unit(2), **options)


def test_sklearn_backend_accepts_other_covariances() -> None:
    t = ALPGMM(TaskSpace.unit(2), fit_rate=50, covariance_type="diag", gmm_backend="sklearn")
    run(t, 50)
    assert t.gmm_.covariances.shape == (t.gmm_.k, 3, 3)


def test_task_space_must_be_a_task_space() -> None:
    with pytest.raises(TypeError, match=r"task_space must be a spalp\.TaskSpace"):
        ALPGMM([[0, 0], [1, 1]])  # type: ignore[arg-type]


# ---------------------------------------------------------------------- behaviour
REGION_LO, REGION_HI = np.array([0.6, 0.1]), np.array([0.8, 0.3])  # 4 % of the unit square


def region_share(teacher: Teacher, n: int = 3000, skip: int = 250) -> float:
    """Share of post-bootstrap tasks inside the only learnable region.

    The reward of a task inside the region grows with the number of earlier tasks inside it
    (the agent "learns" there); elsewhere it is always 0 (nothing can be learned).
    """
    count, inside = 0, []
    for _ in range(n):
        x = teacher.sample()
        hit = bool(np.all((x >= REGION_LO) & (x <= REGION_HI)))
        teacher.update(x, min(1.0, count / 400.0) if hit else 0.0)
        count += hit
        inside.append(hit)
    return float(np.mean(inside[skip:]))


def test_progress_teachers_concentrate_on_learnable_region() -> None:
    space = TaskSpace.unit(2)
    uniform_share = 0.04
    random_share = region_share(RandomTeacher(space, seed=0))
    alp_share = region_share(ALPGMM(space, seed=0))
    spalp_share = region_share(SPALP(space, reward_range=(0.0, 1.0), seed=0))
    assert abs(random_share - uniform_share) < 0.015
    assert alp_share > 5 * uniform_share
    assert spalp_share > 5 * uniform_share


# ---------------------------------------------------------------------- registry
def test_registry_names_and_aliases() -> None:
    assert {"random", "alp-gmm", "spalp"} <= set(available())
    space = TaskSpace.unit(2)
    for name, cls in [
        ("random", RandomTeacher),
        ("uniform", RandomTeacher),
        ("alp-gmm", ALPGMM),
        ("alp_gmm", ALPGMM),
        ("ALPGMM", ALPGMM),
        ("spalp", SPALP),
        ("SPALP", SPALP),
        ("self-paced-alp", SPALP),
    ]:
        assert get_class(name) is cls
        options = {"reward_range": (0.0, 1.0)} if cls is SPALP else {}
        t = make(name, space, seed=3, **options)
        assert type(t) is cls
        assert t.seed == 3
    assert RandomTeacher.name == "random" and ALPGMM.name == "alp-gmm" and SPALP.name == "spalp"


def test_make_passes_options() -> None:
    t = make("alp-gmm", TaskSpace.unit(2), fit_rate=77, random_ratio=0.1, k_range=(2, 4))
    assert (t.fit_rate, t.random_ratio, t.k_range) == (77, 0.1, (2, 4))
    assert t.get_params()["fit_rate"] == 77


def test_make_unknown_name() -> None:
    names = "adr, alp-gmm, covar-gmm, currot, "
    with pytest.raises(ValueError, match=f"unknown teacher 'nope'; available: {names}"):
        make("nope", TaskSpace.unit(2))
    with pytest.raises(TypeError, match="teacher name must be a string"):
        get_class(3)  # type: ignore[arg-type]


def test_make_bad_option_name() -> None:
    with pytest.raises(TypeError, match="bad options for teacher 'alp-gmm'"):
        make("alp-gmm", TaskSpace.unit(2), fit_rat=50)


def test_metrics_are_floats() -> None:
    for t in all_teachers(TaskSpace.unit(2), seed=0):
        run(t, 60)
        m = t.metrics()
        assert m["n_episodes"] == 60.0
        assert all(isinstance(v, float) for v in m.values())
