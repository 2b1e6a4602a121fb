"""Hostile input, round 3 (issue #19): task spaces, teacher options and state files that were
silently accepted or vaguely reported. Each case is refused with a message naming the value, the
parameter (or the state field) and what is allowed."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from _helpers import assert_edit_refused, edit_scalar
from spalp import TaskSpace
from spalp.teachers import Teacher, TeacherStateError, available, make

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


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"init_std": [1e300, 1e300]}, r"init_std must lie within 1e-50 to 1e\+50 times the "
         r"range of its dimension .*got \[1e\+300, 1e\+300\]: dimension 0 \(height\) is 1e\+300, "
         r"allowed \[2e-50, 2e\+50\]"),
        ({"init_std": [1.0, 1e-300]}, r"init_std .*dimension 1 \(gap\) is 1e-300"),
        ({"target_std": [1e-300, 1.0]}, r"target_std must lie within .*dimension 0 \(height\)"),
        ({"std_lower_bound": [0.1, 1e60]}, r"std_lower_bound must lie within .*is 1e\+60"),
    ],
)
def test_spdl_standard_deviations_that_would_overflow(options: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make("spdl", SPACE, **options)


def test_spdl_stds_at_the_limits_give_finite_kl() -> None:
    wide = make("spdl", SPACE, init_std=[2e50, 4e50], target_std=[2e-50, 4e-50])
    assert math.isfinite(wide.kl_to_target())
    tiny = TaskSpace([0.0], [1e-300])  # the limits underflow to 0 there: any std > 0 passes
    assert math.isfinite(make("spdl", tiny, target_std=[5e-324]).kl_to_target())


# ---------------------------------------------------------------------- state dicts and paths
@pytest.mark.parametrize(
    ("state", "match"),
    [
        (None, r"load_state_dict needs a dict \{'meta': \.\.\., 'arrays': \.\.\.\}.*got NoneType"),
        ([1, 2], r"needs a dict .*got list \[1, 2\]"),
        ({"meta": [1], "arrays": {}}, r"state\['meta'\] must be a dict \(JSON object\), got list"),
        ({"meta": {"format_version": 2}, "arrays": [1]}, r"state\['arrays'\] must be a dict of"),
    ],
)
def test_load_state_dict_needs_a_state_dict(state: Any, match: str) -> None:
    teacher = make("random", SPACE, seed=0)
    with pytest.raises(TeacherStateError, match=match):
        teacher.load_state_dict(state)


@pytest.mark.parametrize("path", ["", ".", "..", "sub/..", "/"])
def test_save_needs_a_file_name(path: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    teacher = make("random", SPACE, seed=0)
    with pytest.raises(ValueError, match=rf"save needs a file name, got {path!r}: an empty path"):
        teacher.save(path)
    with pytest.raises(TypeError, match="save needs a file path"):
        teacher.save(None)  # type: ignore[arg-type]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sub"]


# ---------------------------------------------------------------------- state files
def played(name: str, episodes: int = 40, **options: Any) -> Teacher:
    """A ``name`` teacher on SPACE, fitted or split a few times."""
    if name in ("alp-gmm", "spalp", "covar-gmm"):
        options = {"fit_rate": 12, "k_range": (1, 3), **options}
    if name == "spalp":
        options.setdefault("reward_range", (-1.0, 1.0))
    if name == "riac":
        options = {"max_region_size": 10, **options}
    if name == "spdl":
        options = {"update_every": 5, "offset": 1, **options}
    teacher = make(name, SPACE, seed=3, **options)
    rng = np.random.default_rng(5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(episodes):
            task = teacher.sample()
            teacher.update(task, float(0.4 * math.sin(i) + 0.3 * task[0] + 0.1 * rng.random()))
    return teacher


def saved(tmp_path: Path, name: str, **options: Any) -> tuple[Teacher, Path]:
    teacher = played(name, **options)
    return teacher, teacher.save(tmp_path / f"{name}.npz")


def set_rng(field: str, value: Any) -> Any:
    def edit(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        target = meta["rng"]
        *inner, last = field.split(".")
        for key in inner:
            target = target[key]
        if value is _DELETE:
            del target[last]
        else:
            target[last] = value

    return edit


_DELETE = object()
RNG_EDITS = [
    ("state", {"state": 1, "inc": 2}, r"'rng' field 'state\.inc' must be odd .*got 2"),
    ("state.inc", 2, r"'state\.inc' must be odd \(a PCG64 increment\), got 2"),
    ("state.inc", -1, r"'state\.inc' must be in \[0, 2\*\*128\), got -1"),
    ("state.state", 2**128, r"'state\.state' must be in \[0, 2\*\*128\)"),
    ("state.state", "1", r"'state\.state' must be an integer, got '1'"),
    ("state.state", 1.0, r"'state\.state' must be an integer, got 1\.0"),
    ("state.extra", 1, "field 'state' must be an object with the keys 'inc' and 'state'"),
    ("state", 7, "field 'state' must be an object"),
    ("has_uint32", 2, r"'has_uint32' must be in \[0, 2\*\*1\), got 2"),
    ("has_uint32", True, "'has_uint32' must be an integer, got True"),
    ("uinteger", 2**32, r"'uinteger' must be in \[0, 2\*\*32\)"),
    ("uinteger", -1, r"'uinteger' must be in \[0, 2\*\*32\), got -1"),
    ("uinteger", _DELETE, "'rng' must have exactly the keys"),
    ("extra", 0, "'rng' must have exactly the keys"),
]


@pytest.mark.parametrize("name", available())
@pytest.mark.parametrize(
    ("field", "value", "match"), RNG_EDITS, ids=[f"{f}={v!r:.12}" for f, v, _ in RNG_EDITS]
)
def test_garbage_rng_states_are_refused(
    name: str, field: str, value: Any, match: str, tmp_path: Path
) -> None:
    teacher, path = saved(tmp_path, name)
    assert_edit_refused(path, set_rng(field, value), match, teacher)


def test_valid_rng_states_load(tmp_path: Path) -> None:
    """A generator holding half of a 64-bit draw (has_uint32 = 1), and one that used it (0, with
    the stale half kept in uinteger), both round-trip."""
    teacher = make("random", SPACE, seed=0)
    teacher.rng_.integers(10)
    assert teacher.rng_.bit_generator.state["has_uint32"] == 1
    Teacher.load(teacher.save(tmp_path / "a"))
    teacher.rng_.integers(10)
    state = teacher.rng_.bit_generator.state
    assert state["has_uint32"] == 0 and state["uinteger"] != 0
    loaded = Teacher.load(teacher.save(tmp_path / "b"))
    assert loaded.rng_.random() == teacher.rng_.random()


def test_riac_n_episodes_must_match_the_pairs_held(tmp_path: Path) -> None:
    teacher, path = saved(tmp_path, "riac", discard_ratio=0.3, min_dims_range_ratio=0.45)
    assert teacher.n_episodes_ == 40 and teacher.tree_.n_nodes > 1 and teacher.n_failed_splits_
    for n in (39, 41):
        assert_edit_refused(
            path, lambda meta, arrays, n=n: meta.update(n_episodes=n),
            rf"'n_episodes' is {n}, but the leaves hold \d+ pairs and the \d+ failed splits "
            r"\(scalar 'n_failed_splits'\) dropped \d+: n_episodes must be 40", teacher,
        )  # fmt: skip
    failed = teacher.n_failed_splits_
    assert_edit_refused(path, edit_scalar("n_failed_splits", failed + 1), "n_episodes", teacher)
    assert_edit_refused(
        path, edit_scalar("n_abandoned_cuts", 10**6), "scalar 'n_abandoned_cuts' is 1000000",
        teacher,
    )  # fmt: skip


@pytest.mark.parametrize(
    "options", [{"discard_ratio": 0.0}, {"min_region_size": 0, "min_dims_range_ratio": 0.01}]
)
def test_riac_states_whose_leaves_may_hold_m_plus_one_pairs_load(options: dict[str, Any]) -> None:
    """With discard_ratio = 0 (a failed split drops nothing) or min_region_size = 0 (a split
    may leave every pair on one side) a leaf may hold M + 1 pairs and lose pairs to its FIFO:
    every such state loads (min_region_size = 0 states were refused before)."""
    teacher = make("riac", SPACE, seed=1, max_region_size=8, **options)
    rng = np.random.default_rng(0)
    for i in range(400):
        task = teacher.sample() if i % 2 else np.clip([0.6, 0.2] + 0.01 * rng.normal(size=2),
                                                      SPACE.low, SPACE.high)  # fmt: skip
        teacher.update(task, float(rng.random()))
        fresh = make("riac", SPACE, seed=1, max_region_size=8, **options)
        fresh.load_state_dict(teacher.state_dict())


def _reversed_scores(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    arrays["gmm_scores"] = arrays["gmm_scores"][::-1].copy()


def _shifted_criterion(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """The selected candidate's criterion and the fit records that repeat it moved together."""
    scores, fits = arrays["gmm_scores"], arrays["fits"]
    column = 2 if fits.shape[1] == 4 and "block_tasks" in arrays else 3
    best = float(scores[:, 1].min())
    scores[scores[:, 1] == best, 1] = best - 1.0
    fits[fits[:, column] == best, column] = best - 1.0


@pytest.mark.parametrize("name", ["alp-gmm", "spalp", "covar-gmm"])
def test_mixture_scores_must_be_those_of_the_fit(name: str, tmp_path: Path) -> None:
    teacher, path = saved(tmp_path, name)
    assert teacher.gmm_ is not None and len(teacher.gmm_.scores) == 3
    assert_edit_refused(path, _reversed_scores, "must list the candidates in increasing k", teacher)
    assert_edit_refused(
        path, _shifted_criterion,
        r"the saved mixture's criterion .* is not the .* that its log-likelihood \(scalar "
        r"'gmm_log_likelihood'\) gives on 12 rows", teacher,
    )  # fmt: skip


def test_alp_gmm_warned_clip_needs_a_reward_range(tmp_path: Path) -> None:
    teacher, path = saved(tmp_path, "alp-gmm")
    assert_edit_refused(
        path, edit_scalar("warned_clip", True),
        r"scalar 'warned_clip' is true, but this teacher never clips a reward \(it has "
        r"reward_range=None", teacher,
    )  # fmt: skip
    clipping, path = saved(tmp_path, "spalp", reward_range=(-0.2, 0.2))
    assert clipping._warned_clip
    Teacher.load(path)
