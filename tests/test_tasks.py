"""Tests of :class:`spalp.TaskSpace`: validation, unit-cube mappings, task checks."""

from __future__ import annotations

import numpy as np
import pytest

from spalp import TaskSpace


def space() -> TaskSpace:
    return TaskSpace([0.0, -1.0], [3.0, 5.0], names=["height", "spacing"])


# ---------------------------------------------------------------------- construction
def test_basic_attributes() -> None:
    s = space()
    assert s.dim == 2
    assert s.names == ("height", "spacing")
    assert s.low.dtype == np.float64 and s.high.dtype == np.float64
    np.testing.assert_array_equal(s.low, [0.0, -1.0])
    np.testing.assert_array_equal(s.high, [3.0, 5.0])
    assert TaskSpace([0, 0], [1, 1]).names == ("x0", "x1")


def test_scalar_bounds_mean_one_dimension() -> None:
    s = TaskSpace(0.0, 2.0)
    assert s.dim == 1
    np.testing.assert_array_equal(s.check(1.5), [1.5])


def test_bounds_are_read_only() -> None:
    s = space()
    with pytest.raises(ValueError):
        s.low[0] = 10.0


def test_unit_constructor() -> None:
    s = TaskSpace.unit(3)
    assert s.dim == 3
    np.testing.assert_array_equal(s.low, np.zeros(3))
    np.testing.assert_array_equal(s.high, np.ones(3))
    for bad in (0, -1, 1.5):
        with pytest.raises(ValueError, match="dim must be a positive integer"):
            TaskSpace.unit(bad)


@pytest.mark.parametrize(
    ("low", "high", "match"),
    [
        ([0.0, 0.0], [1.0], "same shape"),
        ([[0.0, 0.0]], [[1.0, 1.0]], "1-D"),
        ([], [], "at least one dimension"),
        ([0.0, np.nan], [1.0, 1.0], "finite"),
        ([0.0, 0.0], [1.0, np.inf], "finite"),
        ([0.0, 2.0], [1.0, 2.0], r"dimension 1 has low=2\.0 >= high=2\.0"),
        ([0.0, 3.0], [1.0, 2.0], r"dimension 1 has low=3\.0 >= high=2\.0"),
    ],
)
def test_bad_bounds(low: list, high: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TaskSpace(low, high)


def test_names_length_must_match() -> None:
    with pytest.raises(ValueError, match="3 names for 2 dimensions"):
        TaskSpace([0, 0], [1, 1], names=["a", "b", "c"])


# ---------------------------------------------------------------------- checks
def test_check_returns_new_float_array() -> None:
    s = space()
    task = [1, 2]
    out = s.check(task)
    assert out.dtype == np.float64 and out.shape == (2,)
    np.testing.assert_array_equal(out, [1.0, 2.0])
    src = np.array([1.0, 2.0])
    assert s.check(src) is not src


@pytest.mark.parametrize("task", [[1.0], [1.0, 2.0, 3.0], [[1.0, 2.0]], 1.0])
def test_check_wrong_shape(task: object) -> None:
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        space().check(task)


def test_check_not_numeric() -> None:
    with pytest.raises(ValueError, match="numeric"):
        space().check(["a", "b"])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_check_not_finite_names_dimension(bad: float) -> None:
    with pytest.raises(ValueError, match=r"finite; dimension 1 \(spacing\)"):
        space().check([1.0, bad])


def test_check_out_of_bounds_names_dimension_value_and_bounds() -> None:
    with pytest.raises(ValueError) as info:
        space().check([1.0, 5.5])
    msg = str(info.value)
    assert "dimension 1 (spacing)" in msg
    assert "5.5" in msg
    assert "[-1.0, 5.0]" in msg
    with pytest.raises(ValueError, match=r"dimension 0 \(height\) is -0\.1"):
        space().check([-0.1, 0.0])


def test_check_what_label() -> None:
    with pytest.raises(ValueError, match=r"^goal must have shape"):
        space().check([1.0], what="goal")


def test_check_tolerance_clips_round_off() -> None:
    s = space()
    # Within 1e-9 of the width (3 and 6) outside the bounds: accepted and clipped onto them.
    out = s.check([3.0 + 1e-9, -1.0 - 5e-9])
    np.testing.assert_array_equal(out, [3.0, -1.0])
    # Beyond the tolerance: rejected.
    with pytest.raises(ValueError, match="outside the task space"):
        s.check([3.0 + 1e-8, 0.0])
    assert s.contains([3.0, 5.0])
    assert not s.contains([3.1, 0.0])
    assert not s.contains([1.0])


# ---------------------------------------------------------------------- mappings
def test_unit_round_trip() -> None:
    s = space()
    rng = np.random.default_rng(0)
    tasks = s.sample_uniform(rng, size=1000)
    assert tasks.shape == (1000, 2)
    unit = s.to_unit(tasks)
    assert unit.min() >= 0.0 and unit.max() <= 1.0
    np.testing.assert_allclose(s.from_unit(unit), tasks, rtol=0, atol=1e-12)
    u = rng.random((50, 2))
    np.testing.assert_allclose(s.to_unit(s.from_unit(u)), u, rtol=0, atol=1e-12)


def test_mapping_values_by_hand() -> None:
    s = space()
    np.testing.assert_array_equal(s.to_unit([1.5, 2.0]), [0.5, 0.5])
    np.testing.assert_array_equal(s.from_unit([0.0, 1.0]), [0.0, 5.0])
    np.testing.assert_array_equal(s.from_unit([1.0 / 3.0, 0.5]), [1.0, 2.0])


def test_from_unit_clips() -> None:
    s = space()
    np.testing.assert_array_equal(s.from_unit([1.5, -0.5]), [3.0, -1.0])


def test_sample_uniform_shapes_and_bounds() -> None:
    s = space()
    rng = np.random.default_rng(3)
    one = s.sample_uniform(rng)
    assert one.shape == (2,)
    many = s.sample_uniform(rng, size=500)
    assert np.all(many >= s.low) and np.all(many <= s.high)


# ---------------------------------------------------------------------- serialisation
def test_dict_round_trip_and_equality() -> None:
    s = space()
    t = TaskSpace.from_dict(s.to_dict())
    assert t == s and hash(t) == hash(s)
    assert s != TaskSpace([0.0, -1.0], [3.0, 5.0])  # other names
    assert s != TaskSpace([0.0, -1.0], [3.0, 6.0], names=["height", "spacing"])
    assert "height" in repr(s)


def test_from_dict_malformed() -> None:
    with pytest.raises(ValueError, match="not a TaskSpace"):
        TaskSpace.from_dict({"low": [0.0]})
