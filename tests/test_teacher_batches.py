"""Batch methods of the Teacher interface equal the sequence of single calls, for every teacher."""

from __future__ import annotations

import numpy as np
import pytest

from spalp import TaskSpace
from spalp.teachers import available, make

SPACE = TaskSpace([0.0, -1.0], [1.0, 1.0], names=("a", "b"))


GMM_TEACHERS = ("alp-gmm", "spalp", "covar-gmm")


def _teacher(name: str):
    options = {"fit_rate": 40, "k_range": (1, 3)} if name in GMM_TEACHERS else {}
    if name == "spalp":
        options["reward_range"] = (0.0, 1.0)
    return make(name, SPACE, seed=3, **options)


def _reward(task: np.ndarray, i: int) -> float:
    return float(np.clip(task[0] * 0.5 + 0.01 * (i % 7), 0.0, 1.0))


@pytest.mark.parametrize("name", available())
def test_batches_equal_single_calls(name):
    single, batched = _teacher(name), _teacher(name)
    for round_ in range(40):  # 320 episodes: several fits, RIAC splits
        tasks = np.stack([single.sample() for _ in range(8)])
        rewards = [_reward(t, round_ * 8 + i) for i, t in enumerate(tasks)]
        for t, r in zip(tasks, rewards, strict=True):
            single.update(t, r, success=r > 0.4)
        got = batched.sample_batch(8)
        assert got.shape == (8, 2) and got.dtype == np.float64
        np.testing.assert_array_equal(got, tasks)
        batched.update_batch(got, rewards, [{"success": r > 0.4} for r in rewards])
    if name in GMM_TEACHERS:
        assert len(batched.fits_) >= 3
    a, b = single.state_dict(), batched.state_dict()
    assert a["meta"] == b["meta"]
    assert sorted(a["arrays"]) == sorted(b["arrays"])
    for key in a["arrays"]:
        np.testing.assert_array_equal(a["arrays"][key], b["arrays"][key], err_msg=key)
    np.testing.assert_array_equal(single.sample_batch(5), batched.sample_batch(5))


def test_an_empty_batch_is_allowed():
    t = _teacher("random")
    assert t.sample_batch(0).shape == (0, 2)
    t.update_batch(np.zeros((0, 2)), [])
    assert t.n_episodes_ == 0


@pytest.mark.parametrize(
    ("tasks", "rewards", "infos", "match"),
    [
        ([[0.5, 0.0], [2.0, 0.0]], [0.1, 0.2], None, "row 1"),
        ([[0.5, 0.0], [0.5, 0.0]], [0.1, "0.2"], None, "row 1"),
        ([[0.5, 0.0], [0.5, 0.0]], [0.1, True], None, "row 1"),
        ([[0.5, 0.0], [0.5, 0.0]], [0.1], None, "as many"),
        ([[0.5, 0.0]], [0.1], [[1]], "row 0.*dict"),
        ("ab", [0.1], None, "not text"),
        ([["0.5", "0"]], [0.1], None, "row 0"),
    ],
)
def test_a_bad_row_leaves_the_teacher_unchanged(tasks, rewards, infos, match):
    t = _teacher("alp-gmm")
    for i in range(30):
        t.update(t.sample(), _reward(np.array([0.3, 0.0]), i))
    before = t.state_dict()
    with pytest.raises(ValueError, match=match):
        t.update_batch(tasks, rewards, infos)
    after = t.state_dict()
    assert before["meta"] == after["meta"]
    for key in before["arrays"]:
        np.testing.assert_array_equal(before["arrays"][key], after["arrays"][key])


@pytest.mark.parametrize("n", [-1, 2.0, True, "3", None])
def test_sample_batch_refuses_non_counts(n):
    with pytest.raises(ValueError, match="sample_batch"):
        _teacher("random").sample_batch(n)
