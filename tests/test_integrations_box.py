"""``TaskSpace.from_box`` / ``TaskSpace.to_box``: spalp task spaces and ``gymnasium.spaces.Box``."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from spalp import TaskSpace
from spalp.teachers import make

gym = pytest.importorskip("gymnasium")
Box = gym.spaces.Box


def space() -> TaskSpace:
    return TaskSpace([0.0, -1.0], [3.0, 5.0], names=("height", "spacing"))


def test_to_box_is_a_float64_box_with_the_same_bounds() -> None:
    box = space().to_box()
    assert isinstance(box, Box)
    assert box.shape == (2,) and box.dtype == np.float64
    np.testing.assert_array_equal(box.low, [0.0, -1.0])
    np.testing.assert_array_equal(box.high, [3.0, 5.0])
    assert box.is_bounded("both")


def test_round_trip_keeps_the_space() -> None:
    s = space()
    assert TaskSpace.from_box(s.to_box(), names=s.names) == s
    assert TaskSpace.from_box(s.to_box()).names == ("x0", "x1")


def test_teacher_tasks_are_in_the_box() -> None:
    s = TaskSpace([0.1, 0.3], [0.2, 0.7])
    box = s.to_box()
    teacher = make("random", s, seed=0)
    assert all(box.contains(teacher.sample()) for _ in range(200))
    assert box.contains(s.low.copy()) and box.contains(s.high.copy())


def test_from_box_of_a_float32_box_takes_its_float32_bounds() -> None:
    box = Box(low=np.float32(0.1), high=np.float32(0.7), shape=(3,), dtype=np.float32)
    s = TaskSpace.from_box(box, names=("a", "b", "c"))
    assert s.dim == 3 and s.names == ("a", "b", "c")
    np.testing.assert_array_equal(s.low, np.full(3, np.float32(0.1), dtype=np.float64))
    # Tasks of this space, cast to the Box's dtype, stay in the Box (its bounds are exact).
    teacher = make("random", s, seed=1)
    assert all(box.contains(teacher.sample().astype(np.float32)) for _ in range(100))
    assert box.contains(s.low.astype(np.float32)) and box.contains(s.high.astype(np.float32))


def test_to_box_float32_rounds_the_bounds() -> None:
    box = TaskSpace([0.1], [0.3]).to_box(np.float32)
    assert box.dtype == np.float32
    assert box.low[0] == np.float32(0.1) and box.high[0] == np.float32(0.3)


@pytest.mark.parametrize("dtype", [np.int64, "int32", bool, "banana"])
def test_to_box_needs_a_floating_dtype(dtype: object) -> None:
    with pytest.raises(ValueError, match="floating-point dtype"):
        space().to_box(dtype)


def test_to_box_refuses_bounds_the_dtype_cannot_hold() -> None:
    with pytest.raises(ValueError, match="do not fit dtype float32"):
        TaskSpace([-1e300], [1e300]).to_box(np.float32)
    with pytest.raises(ValueError, match="do not fit dtype float16"):
        TaskSpace([1.0], [1.0 + 1e-9]).to_box(np.float16)  # the bounds collapse


@pytest.mark.parametrize(
    "box", [gym.spaces.Discrete(3), (0.0, 1.0), None, "Box(0, 1, (2,))"], ids=repr
)
def test_from_box_needs_a_box(box: object) -> None:
    with pytest.raises(TypeError, match=r"needs a gymnasium\.spaces\.Box"):
        TaskSpace.from_box(box)


@pytest.mark.parametrize(
    ("box", "match"),
    [
        (Box(0.0, 1.0, shape=(2, 2)), r"1-D Box, got shape \(2, 2\)"),
        (Box(0.0, 1.0, shape=()), r"1-D Box, got shape \(\)"),
        (Box(0, 10, shape=(2,), dtype=np.int64), "floating-point Box.*int64"),
        (Box(np.zeros(2), np.array([1.0, np.inf]), dtype=np.float64), r"dimension 1 .*high=inf"),
        (Box(-np.inf, np.inf, shape=(1,)), r"dimension 0 .*low=-inf"),
    ],
)
def test_from_box_refuses_what_is_not_a_bounded_1d_float_box(box: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TaskSpace.from_box(box)


def test_from_box_passes_on_task_space_errors() -> None:
    with pytest.raises(ValueError, match="low < high"):
        TaskSpace.from_box(Box(np.array([0.0, 1.0]), np.ones(2), dtype=np.float64))
    with pytest.raises(ValueError, match="3 names for 2 dimensions"):
        TaskSpace.from_box(Box(0.0, 1.0, shape=(2,)), names=("a", "b", "c"))


def test_without_gymnasium(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "gymnasium.spaces", None)  # `from gymnasium.spaces` fails
    with pytest.raises(ImportError, match="to_box needs gymnasium"):
        space().to_box()
    with pytest.raises(TypeError, match=r"needs a gymnasium\.spaces\.Box"):
        TaskSpace.from_box(object())
