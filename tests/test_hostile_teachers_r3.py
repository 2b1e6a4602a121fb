"""Hostile input, round 3 (issue #19): task spaces, teacher options and state files that were
silently accepted or vaguely reported. Each case is refused with a message naming the value, the
parameter (or the state field) and what is allowed."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from spalp import TaskSpace
from spalp.teachers import make

SPACE = TaskSpace([0.0, -1.0], [2.0, 3.0], names=["height", "gap"])


# ---------------------------------------------------------------------- task spaces
@pytest.mark.parametrize(
    ("low", "high", "match"),
    [
        (["0", "0"], ["1", "2"], r"TaskSpace low must be a real number .*got \['0', '0'\]"),
        ([0.0], ["1"], r"TaskSpace high must be .*not strings, bools or None.*got \['1'\]"),
        ([False], [True], r"TaskSpace low .*got \[False\]"),
        (np.array([0.0]), np.array([True]), r"TaskSpace high .*got array\(\[ True\]\)"),
        (None, None, r"TaskSpace low .*got None"),
        ([0.0], [1 + 2j], r"TaskSpace high .*got \[\(1\+2j\)\]"),
        ([0.0, None], [1.0, 1.0], r"TaskSpace low .*got \[0\.0, None\]"),
    ],
)
def test_bounds_must_be_real_numbers(low: Any, high: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TaskSpace(low, high)


@pytest.mark.parametrize(
    ("names", "match"),
    [
        ("ab", r"names must be a sequence \(list or tuple\) of strings.*got 'ab'"),
        (b"ab", r"names must be a sequence.*got b'ab'"),
        ({"a", "b"}, "names must be a sequence"),
        (("a", "a"), r"names must be distinct, got \['a'\] repeated in \('a', 'a'\)"),
        ((1, 2), r"names must be non-empty strings, got 1 in \(1, 2\)"),
        (("a", ""), r"names must be non-empty strings, got '' in"),
        (("a", None), "names must be non-empty strings, got None"),
    ],
)
def test_names_are_distinct_strings(names: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TaskSpace([0.0, 0.0], [1.0, 1.0], names=names)


def test_valid_bounds_and_names_unchanged() -> None:
    s = TaskSpace(np.array([0, 1], dtype=np.int32), (2.5, np.float32(3.0)), names=["a", "b"])
    assert s.low.tolist() == [0.0, 1.0] and s.high.tolist() == [2.5, 3.0]
    assert s.names == ("a", "b")
    assert TaskSpace([0.0, 0.0], [1.0, 1.0], names=np.array(["u", "v"])).names == ("u", "v")
    assert TaskSpace.from_dict(s.to_dict()) == s
    with pytest.raises(ValueError, match="names must be distinct"):
        TaskSpace.from_dict({**s.to_dict(), "names": ["a", "a"]})


# ---------------------------------------------------------------------- teacher options
REWARD_RANGE_TEACHERS = ["spalp", "alp-gmm", "riac", "covar-gmm"]


@pytest.mark.parametrize("name", REWARD_RANGE_TEACHERS)
@pytest.mark.parametrize(
    ("reward_range", "match"),
    [
        (("0", "1"), r"reward_range must be a pair .*got \('0', '1'\) \('0' is not a real"),
        ((False, True), r"reward_range .*got \(False, True\) \(False is not a real number\)"),
        ((0.0, np.True_), r"reward_range .*\(np.True_ is not a real number\)"),
        ("01", r"reward_range must be a pair \(low, high\) of finite real numbers, got '01'"),
        ((0.0, 1.0, 2.0), "reward_range must be a pair"),
        ({0.0: 1, 1.0: 2}, "reward_range must be a pair"),
        ((0, 10**400), r"reward_range must be a pair"),
    ],
)
def test_reward_range_must_be_two_real_numbers(name: str, reward_range: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make(name, SPACE, reward_range=reward_range)


@pytest.mark.parametrize("name", REWARD_RANGE_TEACHERS)
def test_valid_reward_ranges_unchanged(name: str) -> None:
    for given in ([-150, 350], (-150.0, np.float32(350.0)), np.array([-150, 350])):
        assert make(name, SPACE, reward_range=given).reward_range == (-150.0, 350.0)


@pytest.mark.parametrize(
    "bound", ["-0.4", b"-0.4", True, np.False_, [-0.4], None, 10**400, math.nan]
)
def test_reward_bound_must_be_a_number(bound: Any) -> None:
    with pytest.raises(ValueError, match=r"reward_bound must be (a number )?in \(-1, 0\)"):
        make("spalp", SPACE, reward_range=(0, 1), reward_bound=bound)
    assert make("spalp", SPACE, reward_range=(0, 1), reward_bound=np.float32(-0.5)).reward_bound \
        == float(np.float32(-0.5))


@pytest.mark.parametrize("name", ["alp-gmm", "spalp", "covar-gmm"])
@pytest.mark.parametrize(
    ("k_range", "match"),
    [
        ((2.7, 3.2), r"k_range must be a pair .*got \(2\.7, 3\.2\) \(2\.7 is not an integer\)"),
        ((2, 3.5), r"\(3\.5 is not an integer\)"),
        ((True, 3), r"\(True is not an integer\)"),
        (("2", "3"), r"\('2' is not an integer\)"),
        ("23", r"k_range must be a pair \(min, max\) of integers.*got '23'"),
        ((2, math.inf), r"\(inf is not an integer\)"),
        ((2, None), r"\(None is not an integer\)"),
    ],
)
def test_k_range_must_be_integers(name: str, k_range: Any, match: str) -> None:
    options = {"reward_range": (0, 1)} if name == "spalp" else {}
    with pytest.raises(ValueError, match=match):
        make(name, SPACE, k_range=k_range, **options)
    assert make(name, SPACE, k_range=(2.0, np.int64(3)), **options).k_range == (2, 3)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"reg_covar": math.inf}, r"reg_covar >= 0, both finite, got tol=0\.001, reg_covar=inf"),
        ({"reg_covar": "1e-6"}, r"reg_covar must be a real number >= 0 \(finite\), got '1e-6'"),
        ({"tol": "1e-3"}, r"tol must be a real number > 0 \(finite\), got '1e-3'"),
        ({"tol": True}, r"tol must be a real number"),
        ({"tol": math.inf}, r"need tol > 0 .*both finite"),
        ({"tol": 10**400}, r"tol must be a real number"),
        ({"random_ratio": "0.2"}, r"random_ratio must be a real number in \[0, 1\], got '0\.2'"),
        ({"random_ratio": 10**400}, r"random_ratio must be a real number in \[0, 1\]"),
        ({"normalize_tasks": "no"}, "normalize_tasks must be True or False, got 'no'"),
        ({"normalize_tasks": 0}, "normalize_tasks must be True or False, got 0"),
        ({"n_init": 0}, "n_init must be a positive integer, got 0"),
        ({"n_init": 1.5}, "n_init must be a positive integer, got 1.5"),
        ({"ladder_step": np.array(0.1)}, r"ladder_step must be a number in \(0, 1\)"),
    ],
)
def test_alp_gmm_family_options(options: dict[str, Any], match: str) -> None:
    for name in ("alp-gmm", "spalp"):
        if "ladder_step" in options and name != "spalp":
            continue
        extra = {"reward_range": (0, 1)} if name == "spalp" else {}
        with pytest.raises(ValueError, match=match):
            make(name, SPACE, **options, **extra)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"n_init": 0}, "n_init must be a positive integer, got 0"),
        ({"n_init": -2}, "n_init must be a positive integer, got -2"),
        ({"n_init": "1"}, "n_init must be a positive integer, got '1'"),
        ({"normalize_tasks": "no"}, "normalize_tasks must be True or False, got 'no'"),
        ({"reg_covar": math.inf}, r"reg_covar must be a finite number in \[0\.0, inf\]"),
    ],
)
def test_covar_gmm_options(options: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make("covar-gmm", SPACE, **options)
