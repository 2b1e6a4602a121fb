"""Tests of the CURROT teacher: its numerical parts by hand (kernel regression, sliced
Wasserstein plan, ball candidates, success buffer), defaults and sampling, the schedule, the
threshold and the wait, movement towards the target, determinism, bit-exact resume, state
validation, bad parameters and hostile rewards."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _helpers import assert_edit_refused, assert_same_state
from _helpers import edit_array as _arr
from _helpers import edit_scalar as _scalar
from _helpers import put_value as _put
from spalp import TaskSpace
from spalp.teachers import CURROT, Teacher, TeacherStateError, make
from spalp.teachers import _currot_ops as ops

# The reference's point mass 2D bounds and its CURROT settings (delta 4, epsilon 0.5).
SPACE = TaskSpace([-4.0, 0.5], [4.0, 8.0], names=["position", "width"])
POINT_MASS = {"target_mean": [2.5, 0.5], "target_std": [4e-3, 3.75e-3], "perf_lb": 4.0,
              "epsilon": 0.5}  # fmt: skip
FAST = {**POINT_MASS, "n_particles": 30, "update_every": 10}
RNG = np.random.default_rng(0)


def width_learner(task: np.ndarray, i: int) -> float:
    """Return 6 on gates wider than a width that shrinks with the episodes, else 0."""
    return 6.0 if task[1] > max(8.0 - i / 40.0, 0.6) else 0.0


def play(teacher: Teacher, episodes: int, reward: Any = width_learner, start: int = 0) -> None:
    for i in range(start, start + episodes):
        task = teacher.sample()
        teacher.update(task, reward(task, i))


# ---------------------------------------------------------------------- numerical parts
def test_kernel_regression_by_hand() -> None:
    x = np.array([[0.0, 0.0], [0.1, 0.0], [1.0, 1.0]])
    y = np.array([1.0, 3.0, 100.0])
    bw = 0.1
    got = ops.kernel_regression(x, y, np.array([[0.05, 0.0], [0.9, 0.9]]), bw)
    # The first query sees the two near points (within 3 bandwidths) with equal weights; the
    # second sees none within 0.3 and falls back on the nearest points: all three.
    assert got[0] == pytest.approx(2.0)
    d2 = np.array([0.9**2 + 0.9**2, 0.8**2 + 0.9**2, 0.02])
    w = np.exp(-(d2 - d2.min()) / (2 * bw * bw))
    assert got[1] == pytest.approx(float(w @ y / w.sum()))
    shaped = ops.kernel_regression(x, y, np.zeros((4, 5, 2)), bw)
    w = math.exp(-0.01 / (2 * bw * bw))
    assert shaped.shape == (4, 5) and np.allclose(shaped, (1 + 3 * w) / (1 + w))


def test_sliced_wasserstein_step_moves_onto_a_shifted_copy() -> None:
    rng = np.random.default_rng(0)
    source = rng.random((50, 2))
    moves = ops.sliced_wasserstein_step(source, source + np.array([0.3, -0.2]), rng)
    # A translated copy: every 1-D plan matches each point with its own copy, so the mean over
    # the directions u of u u^T t is about t / d (the reference does not rescale it).
    np.testing.assert_allclose(moves.mean(axis=0), [0.15, -0.1], atol=0.03)
    assert moves.shape == (50, 2)


def test_ball_candidates_stay_within_the_radius_and_the_half_ball() -> None:
    rng = np.random.default_rng(1)
    samples = np.full((3, 2), 0.5)
    goals = np.array([[0.9, 0.5], [0.5, 0.52], [0.9, 0.5]])
    half = np.array([True, True, False])
    cand = ops.ball_candidates(samples, goals, 0.2, half, np.ones(2), rng)
    assert cand.shape == (3, ops.N_CANDIDATES, 2)
    steps = cand - samples[:, None, :]
    norms = np.linalg.norm(steps, axis=-1)
    assert (norms[0] <= 0.2 + 1e-12).all() and (norms[1] <= 0.02 + 1e-12).all()
    assert (steps[0, :, 0] >= -1e-12).all()  # the half ball towards the goal
    assert (steps[2, :, 0] < 0).any()  # the full ball


def test_buffer_keeps_the_best_until_delta_then_the_successes() -> None:
    c = np.arange(6, dtype=float)[:, None] / 10
    r = np.array([0.0, 5.0, 1.0, 2.0, 4.0, 3.0])
    empty = (np.empty((0, 1)), np.empty(0))
    kept_c, kept_r, added, reached = ops.buffer_update(empty, (c, r), 2.5, False, 4, c, RNG)
    assert kept_r.tolist() == [2.0, 3.0, 4.0, 5.0] and not reached  # sorted, the 4 best
    assert added.tolist() == [False, True, False, True, True, True]
    np.testing.assert_array_equal(kept_c[:, 0], [0.3, 0.5, 0.4, 0.1])
    # The next batch: episodes at or above the median (4.0) replace the lowest entries, and the
    # old median (4.0) exceeds delta = 2.5.
    batch = (np.array([[0.7], [0.8]]), np.array([4.5, 1.0]))
    kept_c, kept_r, added, reached = ops.buffer_update(
        (kept_c, kept_r), batch, 2.5, False, 4, c, RNG
    )
    assert kept_r.tolist() == [3.0, 4.0, 4.5, 5.0] and added.tolist() == [True, False] and reached
    # After delta: a success replaces the lowest entry below delta, a failure is not added.
    buffer = (np.array([[0.1], [0.2], [0.3]]), np.array([1.0, 3.0, 2.0]))
    batch = (np.array([[0.7], [0.8]]), np.array([3.5, 0.5]))
    kept_c, kept_r, added, _ = ops.buffer_update(buffer, batch, 2.5, True, 4, c, RNG)
    assert kept_r.tolist() == [3.5, 3.0, 2.0] and added.tolist() == [True, False]


def test_full_buffer_of_successes_keeps_what_is_closest_to_the_targets() -> None:
    buffer = (np.array([[0.0], [0.5], [1.0]]), np.array([3.0, 3.0, 3.0]))
    batch = (np.array([[0.9]]), np.array([4.0]))
    targets = np.array([[0.9], [0.95], [1.0]])
    kept_c, _, added, _ = ops.buffer_update(buffer, batch, 2.5, True, 3, targets, RNG)
    assert sorted(kept_c[:, 0].tolist()) == [0.5, 0.9, 1.0] and added.tolist() == [True]


def test_buffer_draw_noise_grows_below_delta_and_stays_in_the_box() -> None:
    rng = np.random.default_rng(2)
    buffer = (np.array([[0.2], [0.8]]), np.array([5.0, 5.0]))
    stds = (np.array([1e-4]), np.array([0.25]))
    draws = ops.buffer_draw(buffer, 4.0, True, 0.0, stds, 200, np.ones(1), rng)
    assert draws.shape == (200, 1) and np.abs(draws - 0.2).min() < 1e-3
    assert np.minimum(np.abs(draws - 0.2), np.abs(draws - 0.8)).max() < 1e-3  # no extra noise
    failing = (np.array([[0.5], [0.5]]), np.array([0.0, 0.0]))
    draws = ops.buffer_draw(failing, 4.0, True, 0.0, stds, 500, np.ones(1), rng)
    assert 0.15 < draws.std() < 0.3 and (draws >= 0).all() and (draws <= 1).all()


# ---------------------------------------------------------------------- defaults and sampling
def test_generic_defaults_work_on_any_space() -> None:
    for space in (TaskSpace.unit(1), SPACE, TaskSpace([-1e300, 0.0], [1e300, 1e-300]),
                  TaskSpace([0.0] * 5, [1e-300] * 5)):  # fmt: skip
        teacher = make("currot", space, seed=0)
        play(teacher, 45, lambda t, i: float(i % 7))
        assert teacher.n_updates == 2 and math.isfinite(teacher.performance_)
        assert space.contains(teacher.sample())
    teacher = CURROT(SPACE)
    assert teacher.n_particles == 100 and teacher.update_every == 20
    assert teacher.epsilon_ == pytest.approx((math.hypot(8.0, 7.5) / 16) ** 2)
    assert teacher.particles_.shape == (100, 2) and SPACE.contains(teacher.particles_[0])


def test_samples_are_particles_plus_a_thousandth_of_the_range() -> None:
    teacher = CURROT(SPACE, seed=4)
    tasks = teacher.sample_batch(500)
    gaps = np.abs(tasks[:, None, :] - teacher.particles_[None, :, :]).max(axis=-1).min(axis=1)
    assert (gaps <= 8e-3 + 1e-12).all()
    assert len({tuple(p) for p in teacher.particles_}) == 100


def test_schedule_updates_every_batch_and_keeps_the_batch_between() -> None:
    teacher = make("currot", SPACE, seed=1, **FAST)
    play(teacher, 9)
    assert teacher.n_updates == 0 and len(teacher.batch_returns_) == 9
    assert math.isnan(teacher.performance_) and not len(teacher.success_returns_)
    play(teacher, 1, start=9)
    assert teacher.n_updates == 1 and len(teacher.batch_returns_) == 0
    assert len(teacher.success_returns_) == 10 and math.isfinite(teacher.min_return_)


def test_wait_until_threshold_keeps_the_particles() -> None:
    waiting = make("currot", SPACE, seed=2, wait_until_threshold=True, **FAST)
    before = waiting.particles_.copy()
    play(waiting, 40, lambda t, i: 1.0)
    np.testing.assert_array_equal(waiting.particles_, before)
    assert waiting.n_waits_ == 4 and not waiting.threshold_reached_
    moving = make("currot", SPACE, seed=2, **FAST)
    play(moving, 40, lambda t, i: 1.0)
    assert not np.array_equal(moving.particles_, before) and moving.n_waits_ == 0


def test_particles_move_to_the_target_as_the_learner_improves() -> None:
    teacher = make("currot", SPACE, seed=3, wait_until_threshold=True, n_particles=50,
                   **POINT_MASS)  # fmt: skip
    start = teacher.target_distance()
    play(teacher, 700)  # 35 updates
    assert teacher.threshold_reached_ and teacher.delta_reached_
    assert teacher.target_distance() < 0.1 * start
    m = teacher.metrics()
    assert m["mean_width"] == pytest.approx(0.5, abs=0.2) and m["n_updates"] == 35
    assert m["success_buffer_size"] == 50 and m["fail_buffer_size"] > 0


def test_particles_stay_where_the_learner_succeeds() -> None:
    """A learner that only succeeds on wide gates: the particles never go below them."""
    teacher = make("currot", SPACE, seed=5, n_particles=50, **POINT_MASS)
    play(teacher, 400, lambda t, i: 6.0 if t[1] > 5.0 else 0.0)
    assert teacher.threshold_reached_
    assert np.quantile(teacher.particles_[:, 1], 0.1) > 4.5


# ---------------------------------------------------------------------- determinism and state
def test_same_seed_same_stream_and_no_global_rng() -> None:
    np.random.seed(7)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    a, b = make("currot", SPACE, seed=9, **FAST), make("currot", SPACE, seed=9, **FAST)
    play(a, 75)
    play(b, 75)
    assert_same_state(a, b)
    np.testing.assert_array_equal(np.random.get_state()[1], before)  # noqa: NPY002
    c = make("currot", SPACE, seed=10, **FAST)
    assert not np.array_equal(a.particles_, c.particles_)


@pytest.mark.parametrize("cut", [0, 7, 10, 33, 60])
def test_resume_bit_for_bit(cut: int, tmp_path: Path) -> None:
    straight = make("currot", SPACE, seed=6, wait_until_threshold=True, **FAST)
    play(straight, 120)
    first = make("currot", SPACE, seed=6, wait_until_threshold=True, **FAST)
    play(first, cut)
    resumed = Teacher.load(first.save(tmp_path / "t"))
    assert isinstance(resumed, CURROT)
    play(resumed, 120 - cut, start=cut)
    assert_same_state(straight, resumed)
    np.testing.assert_array_equal(straight.sample_batch(5), resumed.sample_batch(5))


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> tuple[CURROT, Path]:
    """A teacher past the threshold, with failures kept, and its state file."""
    teacher = make("currot", SPACE, seed=8, **FAST)
    play(teacher, 505)
    assert teacher.threshold_reached_ and teacher.delta_reached_ and len(teacher.fail_returns_)
    return teacher, teacher.save(tmp_path_factory.mktemp("currot") / "c.npz")


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (_arr("particles", lambda a: a[:-1]), r"'particles' must have shape \(30, 2\)"),
        (_arr("particles", _put((0, 0), 9.0)), "'particles' has contexts outside the task bounds"),
        (_arr("particles", _put((0, 0), math.nan)), "'particles' must be finite"),
        (_arr("batch_returns", lambda a: a[:-1]), r"'batch_returns' must have shape \(5\)"),
        (
            lambda m, a: a.update(
                batch_contexts=np.vstack([a["batch_contexts"]] * 2),
                batch_returns=np.tile(a["batch_returns"], 2),
            ),
            "'batch_contexts' holds 10 episodes, at most 9 fit",
        ),
        (_arr("fail_contexts", lambda a: a[:0]), r"'fail_returns' must have shape \(0\)"),
        (_arr("success_contexts", _put((0, 1), 0.0)), "'success_contexts' has contexts outside"),
        (_scalar("n_waits", 1), "'n_waits' is 1 after 50 updates with wait_until_threshold"),
        (_scalar("min_return", math.nan), r"'min_return' is nan after 50 updates"),
        (_scalar("performance", "x"), "'performance' must be a number"),
        (_scalar("threshold_reached", 1), "'threshold_reached' must be true or false"),
        (_scalar("threshold_reached", False), "'fail_contexts' holds episodes before the thr"),
        (_scalar("extra", 1), r"unexpected scalars \['extra'\]"),
        (lambda m, a: a.update(extra=np.zeros(1)), r"unexpected arrays \['extra'\]"),
        (lambda m, a: m.update(n_episodes=504), "'batch_contexts' holds 5 episodes, after 504"),
    ],
)
def test_damaged_states_are_refused(edit: Any, match: str, saved: tuple[CURROT, Path]) -> None:
    teacher, path = saved
    assert_edit_refused(path, edit, match, teacher)


def test_unsorted_buffer_before_delta_and_early_flags_are_refused(tmp_path: Path) -> None:
    teacher = make("currot", SPACE, seed=8, **FAST)
    play(teacher, 10, lambda t, i: float(i))
    path = teacher.save(tmp_path / "early.npz")
    unsorted = _arr("success_returns", lambda a: a[::-1].copy())
    assert_edit_refused(path, unsorted, "'success_returns' must be sorted until", teacher)
    assert_edit_refused(path, _scalar("delta_reached", True),
                        "'delta_reached' is set after 1 updates", teacher)  # fmt: skip
    fresh = make("currot", SPACE, seed=8, **FAST).save(tmp_path / "fresh.npz")
    assert_edit_refused(fresh, _scalar("threshold_reached", True), "before any update", teacher)


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"perf_lb": math.nan}, "perf_lb must be a finite number"),
        ({"perf_lb": "4"}, "perf_lb must be a real number"),
        ({"epsilon": 0.0}, r"epsilon must be a finite number in \(0.0, inf\]"),
        ({"epsilon": -1.0}, "epsilon must be a finite number"),
        ({"n_particles": 1}, "n_particles must be"),
        ({"update_every": 0}, "update_every must be"),
        ({"update_every": 100}, "update_every must be less than n_particles"),
        ({"wait_until_threshold": 1}, "wait_until_threshold must be True or False"),
        ({"target_mean": [9.0, 1.0]}, "target_mean must be None or 2 finite numbers inside"),
        ({"target_std": [0.0, 1.0]}, "target_std must be None or 2 finite numbers > 0"),
        ({"target_std": [1e300, 1.0]}, "target_std must lie within"),
    ],
)
def test_bad_parameters(options: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make("currot", SPACE, **options)
    with pytest.raises(TypeError, match="bad options for teacher 'currot'"):
        make("currot", SPACE, delta=4.0)


def test_epsilon_that_does_not_fit_the_space_is_refused() -> None:
    with pytest.raises(ValueError, match="epsilon = 1e\\+300 does not fit the task space"):
        CURROT(TaskSpace([0.0], [1e-300]), epsilon=1e300)


def test_bad_updates_leave_the_teacher_unchanged() -> None:
    teacher = make("currot", SPACE, seed=1, **FAST)
    play(teacher, 19)
    twin = make("currot", SPACE, seed=1, **FAST)
    twin.load_state_dict(teacher.state_dict())
    for task, reward in (([0.0, 9.0], 1.0), ([0.0, 1.0], math.nan), ([0.0], 1.0)):
        with pytest.raises(ValueError):
            teacher.update(task, reward)
    assert_same_state(teacher, twin)


def test_an_update_that_raises_inside_leaves_the_teacher_as_it_was(monkeypatch) -> None:
    teacher = make("currot", SPACE, seed=1, **FAST)
    play(teacher, 29)
    twin = make("currot", SPACE, seed=1, **FAST)
    twin.load_state_dict(teacher.state_dict())

    def broken(*args: Any, **kwargs: Any) -> None:
        raise RuntimeError("solver down")

    monkeypatch.setattr(ops, "interpolate", broken)
    with pytest.raises(RuntimeError, match="solver down"):
        teacher.update(teacher.sample_batch(1)[0] * 0 + [0.0, 1.0], 5.0)
    twin.sample()  # the teacher drew one task before the failed update
    assert_same_state(teacher, twin)


@settings(max_examples=30, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
@given(rewards=st.lists(st.one_of(st.floats(allow_nan=False, allow_infinity=False),
                                  st.sampled_from([1.7e308, -1.7e308, 5e-324, 4.0, -0.0])),
                        min_size=10, max_size=60))  # fmt: skip
def test_any_finite_rewards_keep_particles_finite_in_bounds(rewards: list[float]) -> None:
    teacher = make("currot", SPACE, seed=0, **FAST)
    for reward in rewards:
        teacher.update(teacher.sample(), reward)
    assert np.isfinite(teacher.particles_).all() and SPACE.contains(teacher.particles_[0])
    assert ((teacher.particles_ >= SPACE.low) & (teacher.particles_ <= SPACE.high)).all()
    assert all(math.isfinite(v) for v in teacher.metrics().values())
    fresh = CURROT(SPACE, **teacher.get_params())
    fresh.load_state_dict(teacher.state_dict())
    np.testing.assert_array_equal(fresh.sample_batch(3), teacher.sample_batch(3))


def test_a_state_of_another_teacher_is_refused(tmp_path: Path) -> None:
    path = make("spdl", SPACE, seed=0).save(tmp_path / "s")
    with pytest.raises(TeacherStateError, match="holds a SPDL teacher, not a CURROT"):
        CURROT.load(path)
