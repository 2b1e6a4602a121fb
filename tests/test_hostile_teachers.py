"""Hostile inputs for every registered teacher (issue #11).

Property tests throw any finite reward (+-1.7e308, subnormals, -0.0 included) and hostile tasks
(out of bounds, NaN, wrong shapes, lists, strings) at every teacher of the registry: ``sample()``
must always return a finite task inside the bounds, and an update that is rejected (or raises
anywhere, the mixture fit included) must leave the state exactly as it was. A fuzz test damages a
real state file byte by byte: loading either gives a consistent teacher or raises exactly
``TeacherStateError``. Then one test per consistency check of loaded states, each built by editing
a valid state, and the regressions of the issue's reproductions.
"""

from __future__ import annotations

import io
import json
import math
import pickle
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import spalp.teachers.alp_gmm as alp_module
from _helpers import StateEdit, members, zipped
from _helpers import rewrite_state as rewrite
from spalp import TaskSpace
from spalp.teachers import (
    ALPGMM,
    SPALP,
    Teacher,
    TeacherStateError,
    available,
    get_class,
    load,
    make,
)

SPACE = TaskSpace([0.0, -1.0], [2.0, 3.0], names=["height", "gap"])
SETTINGS = settings(
    max_examples=50,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)

# (registry name, options): every registered teacher, plus a few options that change the numerics.
CASES = [(name, {}) for name in available()] + [
    ("alp-gmm", {"normalize_tasks": False, "nn_ties": "earliest", "max_history": 20}),
    ("alp-gmm", {"reward_range": (-8e307, 8e307)}),
    ("spalp", {"reward_range": (-1e-300, 1e-300), "reward_bound": -0.9}),
]
CASE_IDS = [f"{name}{'-' + '-'.join(opts) if opts else ''}" for name, opts in CASES]

EXTREME_REWARDS = [
    1.7e308,
    -1.7e308,
    float(np.finfo(np.float64).max),
    -float(np.finfo(np.float64).max),
    5e-324,
    -5e-324,
    2.2250738585072014e-308,
    -0.0,
    0.0,
    1e300,
    -1e300,
]
FINITE_REWARDS = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False), st.sampled_from(EXTREME_REWARDS)
)


def build(name: str, **options: Any) -> Teacher:
    """A teacher of the registry on SPACE that fits often (every 12 episodes) and fast."""
    cls = get_class(name)
    if issubclass(cls, ALPGMM):
        options = {"fit_rate": 12, "k_range": (1, 3), **options}
    if issubclass(cls, SPALP):
        options.setdefault("reward_range", (-1.0, 1.0))
    return make(name, SPACE, seed=3, **options)


def assert_task_ok(task: object, space: TaskSpace = SPACE) -> None:
    assert isinstance(task, np.ndarray) and task.dtype == np.float64
    assert task.shape == (space.dim,)
    assert np.isfinite(task).all(), task
    assert (space.low <= task).all() and (task <= space.high).all(), task


def assert_same_state(a: dict[str, Any], b: dict[str, Any]) -> None:
    """Two state dicts are identical, bit for bit."""
    assert json.dumps(a["meta"], sort_keys=True) == json.dumps(b["meta"], sort_keys=True)
    assert a["arrays"].keys() == b["arrays"].keys()
    for key, value in a["arrays"].items():
        other = b["arrays"][key]
        assert value.dtype == other.dtype and value.shape == other.shape, key
        assert value.tobytes() == other.tobytes(), key


def assert_consistent(teacher: Teacher) -> None:
    """The teacher's state reloads into a fresh one (every check passes), both then draw the
    same finite tasks inside the bounds, and an ALPGMM's counters agree with its history."""
    if isinstance(teacher, ALPGMM):
        assert teacher.history_.n == teacher.n_episodes_
    fresh = type(teacher)(teacher.task_space, **teacher.get_params())
    fresh.load_state_dict(teacher.state_dict())
    for _ in range(10):
        task = teacher.sample()
        assert_task_ok(task, teacher.task_space)
        np.testing.assert_array_equal(task, fresh.sample())


def play(teacher: Teacher, rewards: list[float]) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # clipped rewards, fits that keep the previous mixture
        for reward in rewards:
            task = teacher.sample()
            assert_task_ok(task, teacher.task_space)
            teacher.update(task, reward)


# ---------------------------------------------------------------------- rewards
@pytest.mark.parametrize(("name", "options"), CASES, ids=CASE_IDS)
@SETTINGS
@given(rewards=st.lists(FINITE_REWARDS, min_size=1, max_size=50))
def test_any_finite_rewards_give_finite_tasks_in_bounds(
    name: str, options: dict[str, Any], rewards: list[float]
) -> None:
    teacher = build(name, **options)
    play(teacher, rewards)
    assert teacher.n_episodes_ == len(rewards)
    assert_consistent(teacher)


@pytest.mark.parametrize("scale", [1e300, 1.7e308])
def test_issue_repro_huge_rewards_with_default_options(scale: float, tmp_path: Path) -> None:
    # Default options: no reward range, fits every 250 episodes.
    teacher = make("alp-gmm", TaskSpace([0, 0], [1, 1]), seed=0)
    rng = np.random.default_rng(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(1010):
            task = teacher.sample()
            if scale > 1e300:
                teacher.update(task, float(rng.choice([-scale, scale])))
            else:
                teacher.update(task, float(rng.uniform(-1, 1) * scale))
    assert teacher.n_episodes_ == teacher.history_.n == 1010
    assert len(teacher.fits_) == 4 and all(f["k"] > 0 for f in teacher.fits_)  # all usable
    tasks = np.array([teacher.sample() for _ in range(1000)])
    assert np.isfinite(tasks).all() and teacher.n_gmm_samples_ > 0
    assert_consistent(Teacher.load(teacher.save(tmp_path / "huge")))


def test_huge_rewards_fit_scaled_alp_column() -> None:
    # ALPs above 2**64 are fitted scaled by a power of two: same choice of component as the same
    # data at ordinary scale, up to reg_covar.
    teacher = make("alp-gmm", SPACE, fit_rate=40, seed=1)
    rng = np.random.default_rng(2)
    for _ in range(40):
        task = teacher.sample()
        teacher.update(task, float(rng.random() * 1e250))
    column = teacher._fit_column(teacher.window_alps(), slice(0, 40))
    assert column.max() <= 2.0**alp_module.ALP_FIT_EXPONENT
    assert np.isfinite(teacher.gmm_.means).all() and teacher.gmm_.means[:, -1].max() > 1e18


def test_failed_fit_keeps_previous_mixture(monkeypatch: pytest.MonkeyPatch) -> None:
    teacher = build("spalp")
    play(teacher, [0.1] * 12)
    mixture = teacher.gmm_
    assert mixture is not None

    def broken(*args: object, **kwargs: object) -> None:
        raise ValueError("a component covariance is not positive definite")

    monkeypatch.setattr(alp_module, "fit_best_mixture", broken)
    with pytest.warns(RuntimeWarning, match="keeps its previous mixture"):
        play_warned(teacher, [0.2] * 12)
    assert teacher.gmm_ is mixture
    assert teacher.fits_[-1]["k"] == 0.0 and math.isnan(teacher.fits_[-1]["criterion"])
    assert teacher.metrics()["k"] == 0.0
    assert_consistent(teacher)


def play_warned(teacher: Teacher, rewards: list[float]) -> None:
    for reward in rewards:
        teacher.update(teacher.sample(), reward)


# ---------------------------------------------------------------------- rejected updates
INVALID_TASKS = st.one_of(
    st.lists(st.floats(0.0, 1.0), max_size=5).filter(lambda v: len(v) != 2),
    st.tuples(st.floats(0.0, 1.0), st.sampled_from([math.nan, math.inf, -math.inf])),
    st.tuples(st.floats(2.0 + 1e-6, 1e308), st.floats(-1.0, 3.0)),
    st.tuples(st.floats(0.0, 2.0), st.floats(-1e308, -1.0 - 1e-6)),
    st.lists(st.text(max_size=3), min_size=2, max_size=2),
    st.sampled_from(
        [
            "0.5",
            "ab",
            b"\x00\x01",
            None,
            {"height": 1.0, "gap": 0.0},
            [True, False],
            [[1.0, 0.0]],
            [1.0, [0.0]],
            [None, 0.0],
            ["1.0", "0.0"],
            [1.0, 10**400],
            np.array([1.0 + 1j, 0.0]),
            np.array([1.0, 0.0], dtype=np.float64)[None],
            np.ma.masked_array([1.0, 0.0], mask=[False, True]),
            1.0,
        ]
    ),
)
INVALID_REWARDS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, "1.0", b"1", True, np.bool_(False), None]),
    st.sampled_from([[1.0], np.array([1.0]), {"r": 1.0}, 1 + 2j, 10**400]),
    st.text(max_size=4),
)
ANY_TASKS = st.tuples(
    st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True)
)

_PREPARED: dict[int, dict[str, Any]] = {}


def prepared(case: int) -> Teacher:
    """A teacher of ``CASES[case]`` restored from a state with a fitted mixture (built once)."""
    name, options = CASES[case]
    teacher = build(name, **options)
    if case not in _PREPARED:
        play(teacher, [0.5 * math.sin(i) for i in range(30)])
        _PREPARED[case] = teacher.state_dict()
    teacher.load_state_dict(_PREPARED[case])
    return teacher


def assert_update_rejected(teacher: Teacher, task: object, reward: object) -> None:
    before = teacher.state_dict()
    with pytest.raises(ValueError):
        teacher.update(task, reward)
    assert_same_state(before, teacher.state_dict())


@pytest.mark.parametrize("case", range(len(CASES)), ids=CASE_IDS)
@SETTINGS
@given(task=INVALID_TASKS)
def test_invalid_tasks_rejected_state_unchanged(case: int, task: object) -> None:
    assert_update_rejected(prepared(case), task, 0.25)


@pytest.mark.parametrize("case", range(len(CASES)), ids=CASE_IDS)
@SETTINGS
@given(reward=INVALID_REWARDS)
def test_invalid_rewards_rejected_state_unchanged(case: int, reward: object) -> None:
    assert_update_rejected(prepared(case), [1.0, 0.5], reward)


@pytest.mark.parametrize("case", range(len(CASES)), ids=CASE_IDS)
@SETTINGS
@given(task=ANY_TASKS, reward=FINITE_REWARDS)
def test_task_accepted_exactly_when_finite_and_in_bounds(
    case: int, task: tuple[float, float], reward: float
) -> None:
    teacher = prepared(case)
    arr = np.array(task)
    tol = 1e-9 * (SPACE.high - SPACE.low)
    inside = (arr >= SPACE.low - tol) & (arr <= SPACE.high + tol)
    valid = bool(np.isfinite(arr).all() and inside.all())
    if not valid:
        assert_update_rejected(teacher, list(task), reward)
        return
    n = teacher.n_episodes_
    play_quiet(teacher, list(task), reward)
    assert teacher.n_episodes_ == n + 1
    assert_task_ok(teacher.sample())


def play_quiet(teacher: Teacher, task: object, reward: float) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        teacher.update(task, reward)


class Boom(Exception):
    """Raised by a sabotaged mixture fit."""


@pytest.mark.parametrize("error", [Boom, KeyboardInterrupt, MemoryError])
@pytest.mark.parametrize("name", ["alp-gmm", "spalp"])
def test_update_raising_in_the_fit_changes_nothing(
    name: str, error: type[BaseException], monkeypatch: pytest.MonkeyPatch
) -> None:
    teacher, twin = build(name), build(name)
    rewards = [0.9 * math.cos(i) for i in range(23)]
    play(teacher, rewards)
    play(twin, rewards)
    task = teacher.sample()
    np.testing.assert_array_equal(task, twin.sample())
    before = teacher.state_dict()

    def sabotaged(*args: object, **kwargs: object) -> None:
        raise error("sabotage")

    with monkeypatch.context() as patch:
        patch.setattr(alp_module, "fit_best_mixture", sabotaged)
        with pytest.raises(error):
            teacher.update(task, -0.95)  # episode 24: a fit (SPALP's alpha is solved first)
    assert_same_state(before, teacher.state_dict())
    # The episode can be reported again, and then both teachers continue identically.
    teacher.update(task, -0.95)
    twin.update(task, -0.95)
    assert_same_state(twin.state_dict(), teacher.state_dict())
    np.testing.assert_array_equal(
        [teacher.sample() for _ in range(20)], [twin.sample() for _ in range(20)]
    )


# ---------------------------------------------------------------------- state files
def fitted_state_file(tmp_path: Path, name: str = "spalp") -> tuple[Teacher, Path]:
    teacher = build(name)
    play(teacher, [0.4 * math.sin(i) for i in range(40)])
    assert teacher.gmm_ is not None
    return teacher, teacher.save(tmp_path / f"{name}.npz")


def damaged(data: bytes, content: dict[str, bytes], rng: np.random.Generator) -> bytes:
    """One random damage: a flipped bit, a truncation or overwritten bytes of the file, or the
    same done to one member (often in its header), re-zipped with valid checksums."""
    kind = int(rng.integers(6))
    if kind < 3:
        raw = bytearray(data)
    else:
        name = list(content)[int(rng.integers(len(content)))]
        raw = bytearray(content[name])
    limit = len(raw) if kind % 2 or len(raw) < 2 else min(len(raw), 160)
    pos = int(rng.integers(max(limit, 1)))
    if kind in (0, 3):
        raw[pos] ^= 1 << int(rng.integers(8))
    elif kind in (1, 4):
        del raw[pos:]
    else:
        raw[pos : pos + int(rng.integers(1, 9))] = rng.bytes(int(rng.integers(1, 9)))
    if kind < 3:
        return bytes(raw)
    return zipped({**content, name: bytes(raw)})


@pytest.mark.parametrize("name", ["alp-gmm", "spalp"])
def test_fuzzed_state_files_load_consistently_or_raise_teacher_state_error(
    name: str, tmp_path: Path
) -> None:
    _, path = fitted_state_file(tmp_path, name)
    data = path.read_bytes()
    content = members(data)
    rng = np.random.default_rng(11)
    target = tmp_path / "fuzzed.npz"
    loaded = 0
    for _ in range(300):
        target.write_bytes(damaged(data, content, rng))
        try:
            teacher = Teacher.load(target)
        except TeacherStateError:
            continue
        loaded += 1
        assert_consistent(teacher)
    assert loaded < 300  # the damage is real


def _set(path: tuple[Any, ...], value: Any) -> StateEdit:
    def edit(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        target = meta
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return edit


def _array(name: str, change: Callable[[np.ndarray], np.ndarray | None]) -> StateEdit:
    def edit(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        out = change(arrays[name])
        if out is not None:
            arrays[name] = out

    return edit


def _assign(index: Any, value: float) -> Callable[[np.ndarray], None]:
    def change(arr: np.ndarray) -> None:
        arr[index] = value

    return change


def _swap_scores(scores: np.ndarray) -> np.ndarray:
    out = scores.copy()
    out[:, 1] = scores[::-1, 1]
    out[np.argmax(scores[:, 1]), 1] = -1e300  # another candidate now has the lowest criterion
    return out


CONSISTENCY_EDITS: list[tuple[str, StateEdit, str]] = [
    ("means NaN", _array("gmm_means", _assign((0, 0), math.nan)), "'gmm_means' must be finite"),
    (
        "cov inf",
        _array("gmm_covariances", _assign((0, 1, 1), math.inf)),
        "'gmm_covariances' must be finite",
    ),
    ("weights sum", _array("gmm_weights", lambda w: w * 0.5), "sum to 1"),
    ("weights sign", _array("gmm_weights", lambda w: np.r_[-w[:1], w[1:] + 2 * w[:1]]), "sum to 1"),
    (
        "cov not square",
        _array("gmm_covariances", lambda c: c[:, :, :-1]),
        "'gmm_covariances'.*shape",
    ),
    (
        "cov not PD",
        _array("gmm_covariances", lambda c: c - 10 * np.eye(c.shape[1])),
        "not positive definite",
    ),
    ("means shape", _array("gmm_means", lambda m: m[:, :-1]), "'gmm_means' must have shape"),
    ("means far", _array("gmm_means", _assign((0, 0), 1e200)), "task means"),
    ("scores", _array("gmm_scores", _swap_scores), "'gmm_scores' selects"),
    ("log-likelihood", _set(("scalars", "gmm_log_likelihood"), math.nan), "log-likelihood"),
    ("criterion name", _set(("scalars", "gmm_criterion"), "bic"), "gmm_criterion"),
    ("has_gmm", _set(("scalars", "has_gmm"), False), "has_gmm"),
    ("no scores", lambda meta, arrays: arrays.pop("gmm_scores"), "has_gmm"),
    ("n_episodes", _set(("n_episodes",), 41), "'n_episodes' is 41, the history holds 40"),
    ("n_episodes < 0", _set(("n_episodes",), -1), "n_episodes.*>= 0"),
    ("n_episodes type", _set(("n_episodes",), "40"), "n_episodes.*integer"),
    ("counter < 0", _set(("scalars", "n_random_samples"), -3), "n_random_samples.*>= 0"),
    ("counter type", _set(("scalars", "n_gmm_samples"), 2.5), "n_gmm_samples.*integer"),
    ("flag type", _set(("scalars", "warned_clip"), "no"), "warned_clip.*true or false"),
    ("tasks outside", _array("tasks", _assign((3, 1), 1.5)), "'tasks'.*outside the unit cube"),
    ("tasks negative", _array("tasks", _assign((0, 0), -1e-12)), "outside the unit cube"),
    ("tasks NaN", _array("tasks", _assign((2, 0), math.nan)), "'tasks' must be finite"),
    ("tasks float32", _array("tasks", lambda t: t.astype(np.float32)), "'tasks'.*float64"),
    ("tasks int", _array("tasks", lambda t: t.astype(np.int64)), "'tasks'.*float64"),
    ("tasks 1-D", _array("tasks", lambda t: t.ravel()), "'tasks' must have shape"),
    ("tasks columns", _array("tasks", lambda t: t[:, :1]), "'tasks' must have shape"),
    ("rewards short", _array("rewards", lambda r: r[:-1]), "inconsistent shapes"),
    ("rewards range", _array("rewards", _assign(5, 1.5)), r"'rewards'.*\[0, 1\]"),
    ("nn_rewards", _array("nn_rewards", _assign(20, 0.123456)), "'nn_rewards'"),
    ("fits missing", _array("fits", lambda f: f[:-1]), "'fits' has 2 records"),
    ("fits episode", _array("fits", _assign((0, 0), 13.0)), "'fits' has 3 records"),
    ("fits k", _array("fits", _assign((1, 1), 9.0)), "numbers of components"),
    ("fits criterion", _array("fits", _assign((1, 3), math.nan)), "NaN criterion"),
    ("fits alpha", _array("fits", _assign((0, 4), -1.0)), "alpha <= 0"),
    ("unexpected", lambda meta, arrays: arrays.update(extra=np.zeros(2)), "unexpected arrays"),
    ("alpha", _set(("scalars", "alpha"), -2.0), "'alpha'"),
    ("alpha off", lambda meta, arrays: _toggle(meta["scalars"], "regularized"), "'alpha'"),
    ("window mean", _set(("scalars", "window_mean"), 3.0), "'window_mean'"),
    ("rng", _set(("rng", "bit_generator"), "MT19937"), "PCG64"),
    ("rng state", _set(("rng", "state", "state"), "x"), "incomplete or malformed"),
    ("scalars type", _set(("scalars",), [1, 2]), "'scalars' must be a JSON object"),
]


def _toggle(values: dict[str, Any], key: str) -> None:
    values[key] = not values[key]


@pytest.mark.parametrize(
    ("edit", "match"),
    [(edit, match) for _, edit, match in CONSISTENCY_EDITS],
    ids=[label for label, _, _ in CONSISTENCY_EDITS],
)
def test_inconsistent_state_is_refused(edit: StateEdit, match: str, tmp_path: Path) -> None:
    teacher, path = fitted_state_file(tmp_path)
    assert_consistent(Teacher.load(rewrite(path, lambda meta, arrays: None)))  # the control
    edited = rewrite(path, edit)
    with pytest.raises(TeacherStateError, match=match) as info:
        Teacher.load(edited)
    assert str(edited) in str(info.value)
    # The same edit of a state dict, into a used teacher: refused, and the teacher unchanged.
    state = Teacher.read_state(edited)
    before = teacher.state_dict()
    with pytest.raises(TeacherStateError, match=match):
        teacher.load_state_dict(state)
    assert_same_state(before, teacher.state_dict())


def test_failed_load_into_fresh_teacher_leaves_it_fresh(tmp_path: Path) -> None:
    _, path = fitted_state_file(tmp_path)
    state = Teacher.read_state(rewrite(path, _set(("scalars", "alpha"), -2.0)))
    fresh = build("spalp")
    before = fresh.state_dict()
    with pytest.raises(TeacherStateError):
        fresh.load_state_dict(state)
    assert_same_state(before, fresh.state_dict())


def npy_member(header: str, data: bytes = b"") -> bytes:
    """A ``.npy`` member with this (possibly broken) header text."""
    text = header.encode("latin1")
    pad = 64 - (10 + len(text) + 1) % 64
    text += b" " * pad + b"\n"
    return b"\x93NUMPY\x01\x00" + len(text).to_bytes(2, "little") + text + data


GOOD = "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }"
BROKEN_MEMBERS = {
    "unterminated header": npy_member("{'descr': '<f8', 'fortran_order': False, 'shape': (2,"),
    "syntax error": npy_member("{'descr': '<f8' 'fortran_order': False, 'shape': (2,), }"),
    "nested header": npy_member("{'descr': " + "[" * 3000 + "]" * 3000 + "}"),
    "huge shape": npy_member(GOOD.replace("(2,)", "(10**15,)"), b"\x00" * 16),
    "shape beyond the data": npy_member(GOOD.replace("(2,)", "(1000000000,)"), b"\x00" * 16),
    "negative shape": npy_member(GOOD.replace("(2,)", "(-2,)"), b"\x00" * 16),
    "text dtype": npy_member(GOOD.replace("<f8", "<U2"), b"\x00" * 16),
    "object dtype": npy_member(GOOD.replace("<f8", "|O"), b"\x00" * 16),
    "not npy": b"garbage",
}


@pytest.mark.parametrize("member", list(BROKEN_MEMBERS), ids=list(BROKEN_MEMBERS))
@pytest.mark.parametrize("where", ["tasks.npy", "__meta__.npy"])
def test_broken_array_headers_raise_teacher_state_error(
    member: str, where: str, tmp_path: Path
) -> None:
    _, path = fitted_state_file(tmp_path)
    content = members(path.read_bytes())
    content[where] = BROKEN_MEMBERS[member]
    broken = tmp_path / "broken.npz"
    broken.write_bytes(zipped(content))
    with pytest.raises(TeacherStateError, match=r"broken\.npz"):
        Teacher.load(broken)


_UNPICKLED: list[str] = []


def _spring(message: str) -> None:
    _UNPICKLED.append(message)


class _Trap:
    """Unpickling it calls :func:`_spring`."""

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return (_spring, ("unpickled!",))


def test_pickled_member_is_never_unpickled(tmp_path: Path) -> None:
    _, path = fitted_state_file(tmp_path)
    content = members(path.read_bytes())
    buffer = io.BytesIO()
    np.save(buffer, np.array([_Trap()], dtype=object), allow_pickle=True)
    content["tasks.npy"] = buffer.getvalue()
    assert pickle.loads(pickle.dumps(_Trap())) is None and _UNPICKLED == ["unpickled!"]
    _UNPICKLED.clear()
    trap = tmp_path / "trap.npz"
    trap.write_bytes(zipped(content))
    with pytest.raises(TeacherStateError, match="not arrays"):
        Teacher.load(trap)
    assert _UNPICKLED == []


@pytest.mark.parametrize(
    "meta",
    [
        b"[" * 100000,
        b'{"a": ' * 40 + b"1" + b"}" * 40,
        b"\xff\xfe not utf-8",
        b'{"format_version": 2, "n_episodes": NaN}',
        b'{"format_version": 2, "n_episodes": 1e999}',
        b"[1, 2]",
    ],
    ids=["deep list", "deep object", "not utf-8", "NaN", "huge float", "not an object"],
)
def test_hostile_metadata_raises_teacher_state_error(meta: bytes, tmp_path: Path) -> None:
    _, path = fitted_state_file(tmp_path)
    content = members(path.read_bytes())
    buffer = io.BytesIO()
    np.save(buffer, np.frombuffer(meta, np.uint8))
    content["__meta__.npy"] = buffer.getvalue()
    broken = tmp_path / "meta.npz"
    broken.write_bytes(zipped(content))
    with pytest.raises(TeacherStateError, match=r"meta\.npz"):
        Teacher.load(broken)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (_set(("params", "k_range"), [2, "x"]), "bad parameters"),
        (_set(("params", "random_ratio"), 10**400), "bad parameters"),
        (_set(("params", "fit_rate"), 10**400), "'fits' has 3 records"),
        (_set(("params",), [1, 2]), "malformed parameters"),
        (_set(("teacher",), ["spalp"]), "malformed"),
        (_set(("task_space", "low"), [0.0, 10**400]), "malformed"),
        (_set(("task_space",), "box"), "malformed"),
    ],
)
def test_hostile_parameters_raise_teacher_state_error(
    edit: StateEdit, match: str, tmp_path: Path
) -> None:
    _, path = fitted_state_file(tmp_path)
    with pytest.raises(TeacherStateError, match=match):
        Teacher.load(rewrite(path, edit))


# ---------------------------------------------------------------------- paths
def test_load_accepts_the_path_save_was_given(tmp_path: Path) -> None:
    teacher = build("alp-gmm")
    play(teacher, [0.1, 0.2, 0.3] * 5)
    for stem in ("plain", "with.dots"):
        written = teacher.save(tmp_path / stem)
        assert written == tmp_path / f"{stem}.npz"
        for loaded in (Teacher.load(tmp_path / stem), ALPGMM.load(str(tmp_path / stem))):
            assert_same_state(teacher.state_dict(), loaded.state_dict())
        assert_same_state(teacher.state_dict(), load(tmp_path / stem).state_dict())
        assert Teacher.read_state(tmp_path / stem)["meta"]["n_episodes"] == 15
    with pytest.raises(FileNotFoundError, match="no teacher state file"):
        Teacher.load(tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match="no teacher state file"):
        Teacher.load(tmp_path / "missing.npz")
    (tmp_path / "folder").mkdir()
    with pytest.raises(TeacherStateError, match="not a regular file"):
        Teacher.load(tmp_path / "folder")


# ---------------------------------------------------------------------- spaces and options
def test_hostile_spaces_and_ranges_are_refused() -> None:
    with pytest.raises(ValueError, match="finite width"):
        TaskSpace([-1e308, 0.0], [1e308, 1.0])
    with pytest.raises(ValueError, match="normalize_tasks=False needs task bounds"):
        ALPGMM(TaskSpace([0.0], [1e200]), normalize_tasks=False)
    with pytest.raises(ValueError, match="finite width"):
        ALPGMM(SPACE, reward_range=(-1.7e308, 1.7e308))
    huge = ALPGMM(TaskSpace([-1e100], [1e100]), normalize_tasks=False, fit_rate=12, seed=0)
    play(huge, [float(v) for v in np.random.default_rng(0).uniform(-1.0, 1.0, 40) * 1.7e308])
    assert_consistent(huge)
