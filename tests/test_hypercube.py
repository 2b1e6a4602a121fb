"""Rules of the toy hypercube environment, checked on small hand-made grids."""

from __future__ import annotations

import time

import numpy as np
import pytest

from spalp.envs import HypercubeEnv
from spalp.envs.hypercube import GROWTHS, UNLOCKS


def centre(env: HypercubeEnv, *index: int) -> np.ndarray:
    """The task at the centre of cube ``index`` (extra task dimensions set to 0.5)."""
    n = env.cubes_per_dim
    x = np.full(env.task_dims, 0.5)
    x[: len(index)] = (np.asarray(index) + 0.5) / n
    return x


def sample(env: HypercubeEnv, index: tuple[int, ...], times: int) -> float:
    """Sample cube ``index`` ``times`` times; return the last reward."""
    task = centre(env, *index)
    r = 0.0
    for _ in range(times):
        r = env.episode(task)
    return r


def learnable(env: HypercubeEnv) -> set[tuple[int, ...]]:
    return {tuple(int(i) for i in ix) for ix in np.argwhere(env.learnable_)}


# ---------------------------------------------------------------------------- linear growth
def test_start_state_only_corner_learnable():
    env = HypercubeEnv(2, 3)
    assert learnable(env) == {(0, 0)}
    assert env.competence_.shape == (3, 3)
    assert not env.competence_.any()
    assert env.score() == 0.0
    assert env.n_episodes_ == 0


def test_locked_cube_gives_zero_and_changes_nothing():
    env = HypercubeEnv(2, 3)
    assert env.episode(centre(env, 1, 0)) == 0.0
    assert env.episode(centre(env, 2, 2)) == 0.0
    assert not env.competence_.any()
    assert env.n_episodes_ == 2


def test_linear_reward_read_after_increment_and_cap():
    env = HypercubeEnv(2, 3)
    rewards = [env.episode(centre(env, 0, 0)) for _ in range(120)]
    assert rewards[:3] == pytest.approx([0.01, 0.02, 0.03])
    assert rewards[74] == pytest.approx(0.75)
    assert rewards[99] == pytest.approx(1.0)
    assert rewards[119] == 1.0  # capped at 100
    assert env.competence_[0, 0] == 100.0
    assert env.n_episodes_ == 120


def test_threshold_unlocks_at_75_but_masters_only_above():
    env = HypercubeEnv(2, 3)
    sample(env, (0, 0), 74)
    assert learnable(env) == {(0, 0)}
    sample(env, (0, 0), 1)  # competence 75: unlocks (>=) ...
    assert learnable(env) == {(0, 0), (1, 0), (0, 1)}
    assert env.score() == 0.0  # ... but is not mastered (> 75)
    sample(env, (0, 0), 1)
    assert env.score() == pytest.approx(100.0 / 9)
    assert env.episode(centre(env, 1, 0)) == pytest.approx(0.01)


def test_diagonal_rule_unlocks_diagonal_successor():
    face = HypercubeEnv(2, 3, unlock="face")
    diag = HypercubeEnv(2, 3, unlock="diagonal")
    for env in (face, diag):
        sample(env, (0, 0), 75)
    assert learnable(face) == {(0, 0), (1, 0), (0, 1)}
    assert learnable(diag) == {(0, 0), (1, 0), (0, 1), (1, 1)}
    # Diagonal: a cube unlocks only its successors (index equal or one more in each dimension).
    sample(diag, (1, 1), 75)
    assert learnable(diag) == {(0, 0), (1, 0), (0, 1), (1, 1), (2, 1), (1, 2), (2, 2)}


def test_face_unlocks_both_directions_face_previous_only_forward():
    """(1, 2) has its previous neighbours (0, 2), (1, 1) locked; only (2, 2) can unlock it."""
    envs = {u: HypercubeEnv(2, 3, unlock=u) for u in ("face", "face_previous")}
    for env in envs.values():
        for cube in [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]:
            assert env.learnable_[cube]
            sample(env, cube, 76)
    assert envs["face"].learnable_[1, 2]
    assert not envs["face_previous"].learnable_[1, 2]
    assert not envs["face"].learnable_[0, 2]


def test_coordinate_one_falls_in_last_cube():
    env = HypercubeEnv(2, 4)
    assert env.cube_of([1.0, 0.25]) == (3, 1)
    assert env.cube_of([0.2499999, 0.0]) == (0, 0)
    single = HypercubeEnv(1, 1)
    assert single.episode(np.array([1.0])) == pytest.approx(0.01)
    # Round-off just above 1 (within TaskSpace's tolerance) is clipped into the last cube.
    assert single.episode(np.array([1.0 + 1e-12])) == pytest.approx(0.02)


def test_extra_task_dimensions_ignored_but_validated():
    env = HypercubeEnv(2, 3, task_dims=4)
    assert env.task_space.dim == 4
    assert env.episode([0.1, 0.1, 0.99, 1.0]) == pytest.approx(0.01)
    assert env.episode([0.1, 0.1, 0.0, 0.3]) == pytest.approx(0.02)
    assert env.competence_[0, 0] == 2.0
    with pytest.raises(ValueError, match="shape"):
        env.episode([0.1, 0.1])
    with pytest.raises(ValueError, match="outside the task space"):
        env.episode([0.1, 0.1, 0.5, 1.5])


@pytest.mark.parametrize(
    "task, match",
    [
        ([0.5, float("nan")], "finite"),
        (np.array([0.5, np.inf]), "finite"),
        (np.array([-0.1, 0.5]), "outside the task space"),
        (np.array([0.5, 1.01]), "outside the task space"),
        (np.array([0.5, 0.5, 0.5]), "shape"),
        (np.array([[0.5, 0.5]]), "shape"),
        ("ab", "numeric"),
    ],
)
def test_bad_tasks_raise(task, match):
    env = HypercubeEnv(2, 3)
    with pytest.raises(ValueError, match=match):
        env.episode(task)
    assert env.n_episodes_ == 0


def test_other_input_types_agree_with_fast_path():
    a, b = HypercubeEnv(2, 5), HypercubeEnv(2, 5)
    rng = np.random.default_rng(3)
    for x in rng.random((300, 2)) * 0.4:
        assert a.episode(x) == b.episode(x.astype(np.float32).tolist())


# ---------------------------------------------------------------------------- transfer
def test_transfer_start_face_zero_counts_unsampled_as_zero():
    env = HypercubeEnv(1, 3, transfer=True)  # defaults: face neighbours, unsampled count 0
    sample(env, (0,), 76)
    # Cube 1: neighbours 0 (76) and 2 (never sampled, 0) -> starts at 38, first reward 39 / 100.
    assert env.episode(centre(env, 1)) == pytest.approx(0.39)
    assert env.episode(centre(env, 1)) == pytest.approx(0.40)


def test_transfer_skip_ignores_unsampled_and_locked_samples():
    env = HypercubeEnv(1, 3, transfer=True, transfer_unsampled="skip")
    env.episode(centre(env, 2))  # sampled while locked: does not count as sampled
    sample(env, (0,), 76)
    assert env.episode(centre(env, 1)) == pytest.approx(0.77)


def test_transfer_corner_and_edges_use_in_grid_neighbours():
    env = HypercubeEnv(2, 3, transfer=True)
    assert env.episode(centre(env, 0, 0)) == pytest.approx(0.01)  # nothing to transfer from
    sample(env, (0, 0), 79)  # competence 80
    # (1, 0) has in-grid face neighbours (0, 0), (2, 0), (1, 1): (80 + 0 + 0) / 3.
    assert env.episode(centre(env, 1, 0)) == pytest.approx((80 / 3 + 1) / 100)
    # Transfer happens only on the first learnable sample.
    assert env.episode(centre(env, 1, 0)) == pytest.approx((80 / 3 + 2) / 100)


def test_transfer_neighbour_sets():
    neighbours = {  # of cube (1, 1) in a 3 x 3 grid
        "face": [(0, 1), (2, 1), (1, 0), (1, 2)],
        "face_previous": [(0, 1), (1, 0)],
        "diagonal": [(0, 1), (1, 0), (0, 0)],
        "all": [(i, j) for i in range(3) for j in range(3) if (i, j) != (1, 1)],
    }

    def first_reward(neigh: str, unlock: str = "face") -> tuple[float, float]:
        env = HypercubeEnv(2, 3, transfer=True, transfer_neighbours=neigh, unlock=unlock)
        sample(env, (0, 0), 90)
        sample(env, (1, 0), 70)
        sample(env, (0, 1), 3)
        assert env.learnable_[1, 1]
        comp = env.competence_
        kind = unlock if neigh == "unlock" else neigh
        expected = np.mean([comp[c] for c in neighbours[kind]]) + 1
        return env.episode(centre(env, 1, 1)) * 100, expected

    for neigh in ("face", "face_previous", "diagonal", "all"):
        got, expected = first_reward(neigh)
        assert got == pytest.approx(expected)
    for unlock in ("face", "diagonal"):
        got, expected = first_reward("unlock", unlock)
        assert got == pytest.approx(expected)
    # Hand check of one value: face neighbours of (1, 0) hold 90, 0, 0 -> start 30.
    env = HypercubeEnv(2, 3, transfer=True)
    sample(env, (0, 0), 90)
    assert env.episode(centre(env, 1, 0)) == pytest.approx(0.31)


def test_transfer_is_capped():
    env = HypercubeEnv(1, 2, transfer=True, transfer_unsampled="skip")
    sample(env, (0,), 100)
    assert env.episode(centre(env, 1)) == 1.0
    assert env.competence_[1] == 100.0


# ---------------------------------------------------------------------------- sigmoid
def test_sigmoid_values_at_chosen_counts():
    env = HypercubeEnv(growth="sigmoid", sigmoid_steps=80, sigmoid_midpoint=0.5,
                       sigmoid_steepness=4)
    f = env.sigmoid_competence
    assert f(0) == 0.0
    assert f(40) == pytest.approx(50.0)  # symmetric logistic: half way at the midpoint
    assert f(80) == 100.0 and f(200) == 100.0
    g = [1 / (1 + np.exp(-4 * (c / 80 - 0.5))) for c in (0, 20, 80)]
    assert f(20) == pytest.approx(100 * (g[1] - g[0]) / (g[2] - g[0]))
    counts = np.arange(0, 81)
    vals = np.array([f(c) for c in counts])
    assert np.all(np.diff(vals) > 0)
    steps = np.diff(vals)
    assert steps[0] < steps[39] > steps[-1]  # slow start, steep middle, saturation
    for v in (0.0, 0.3, 12.5, 50.0, 74.9, 99.0, 100.0):
        assert f(env.sigmoid_count(v)) == pytest.approx(v, abs=1e-9)


def test_sigmoid_episode_rewards_follow_the_curve():
    env = HypercubeEnv(1, 2, growth="sigmoid", sigmoid_steps=30, sigmoid_steepness=6)
    rewards = [env.episode(centre(env, 0)) for _ in range(40)]
    expected = [env.sigmoid_competence(c) / 100 for c in range(1, 41)]
    assert rewards == pytest.approx(expected)
    assert rewards[-1] == 1.0
    assert env.learnable_[1]


def test_sigmoid_transfer_starts_count_where_curve_equals_average():
    env = HypercubeEnv(1, 3, growth="sigmoid", transfer=True, sigmoid_steps=50)
    sample(env, (0,), 50)  # competence 100
    start = env.sigmoid_count(50.0)  # (100 + 0) / 2
    assert env.episode(centre(env, 1)) == pytest.approx(env.sigmoid_competence(start + 1) / 100)
    assert env.episode(centre(env, 1)) == pytest.approx(env.sigmoid_competence(start + 2) / 100)


# ---------------------------------------------------------------------------- score, reset
def test_score_matches_competences_after_random_run():
    env = HypercubeEnv(3, 4, growth="sigmoid", transfer=True)
    rng = np.random.default_rng(0)
    for x in rng.random((6000, 3)):
        env.episode(x)
    comp = env.competence_
    assert 0 < env.score() == pytest.approx(100 * np.mean(comp > 75.0))
    assert np.all((comp >= 0) & (comp <= 100))
    with pytest.raises(ValueError):
        comp[0, 0, 0] = 1.0  # read-only


def test_reset_restores_start_state():
    env = HypercubeEnv(2, 3, transfer=True)
    sample(env, (0, 0), 90)
    sample(env, (1, 0), 5)
    env.reset()
    assert learnable(env) == {(0, 0)}
    assert not env.competence_.any()
    assert env.score() == 0.0 and env.n_episodes_ == 0
    assert env.episode(centre(env, 1, 0)) == 0.0
    assert sample(env, (0, 0), 76) == pytest.approx(0.76)
    # The transfer bookkeeping was reset too: (1, 0) transfers again on its first sample.
    assert env.episode(centre(env, 1, 0)) == pytest.approx((76 / 3 + 1) / 100)


def test_random_teacher_smoke_and_speed():
    env = HypercubeEnv(2, 10)
    tasks = np.random.default_rng(0).random((40_000, 2))
    t0 = time.perf_counter()
    for x in tasks:
        env.episode(x)
    elapsed = time.perf_counter() - t0
    assert 8.0 < env.score() < 25.0  # the paper's random row is 14.67
    assert elapsed < 2.0  # about 0.05 s on one core; generous for a loaded machine


# ---------------------------------------------------------------------------- bad options
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"growth": "exp"}, r"growth must be one of \['linear', 'sigmoid'\]"),
        ({"unlock": "moore"}, r"unlock must be one of \['face', 'face_previous', 'diagonal'\]"),
        ({"transfer_neighbours": "x"}, "transfer_neighbours must be one of"),
        ({"transfer_unsampled": "x"}, r"transfer_unsampled must be one of \['zero', 'skip'\]"),
        ({"dims": 0}, "dims must be a positive integer"),
        ({"dims": 2.5}, "dims must be a positive integer, got 2.5"),
        ({"cubes_per_dim": 0}, "cubes_per_dim must be a positive integer"),
        ({"cubes_per_dim": 10_000, "dims": 2}, "too many"),
        ({"threshold": 101.0}, "threshold must satisfy 0 < threshold <= cap"),
        ({"threshold": 0.0}, "threshold must satisfy"),
        ({"threshold": float("nan")}, "threshold must be a finite number"),
        ({"cap": -1.0}, "cap must be > 0"),
        ({"task_dims": 1}, "task_dims must be >= dims"),
        ({"sigmoid_steps": 0}, "sigmoid_steps must be > 0"),
        ({"sigmoid_midpoint": 1.0}, r"sigmoid_midpoint must be in \(0, 1\)"),
        ({"sigmoid_steepness": -2}, "sigmoid_steepness must be > 0"),
        ({"transfer": "yes"}, "transfer must be True or False"),
        ({"seed": 1.5}, "seed must be an integer or None"),
    ],
)
def test_bad_options_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HypercubeEnv(**kwargs)


def test_option_name_lists():
    assert GROWTHS == ("linear", "sigmoid")
    assert UNLOCKS == ("face", "face_previous", "diagonal")
    env = HypercubeEnv(3, 2, seed=4)
    assert env.n_cubes == 8 and env.seed == 4
    assert "HypercubeEnv(dims=3" in repr(env)
