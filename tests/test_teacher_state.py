"""Tests of teacher state: bit-for-bit resumption after save/load, and clear errors on bad files."""

from __future__ import annotations

import json
import math
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from spalp import TaskSpace
from spalp.teachers import (
    ALPGMM,
    SPALP,
    STATE_FORMAT_VERSION,
    RandomTeacher,
    Teacher,
    TeacherStateError,
    load,
)

SPACE = TaskSpace([0.0, 0.0], [3.0, 6.0], names=["height", "spacing"])


def reward(task: np.ndarray, episode: int) -> float:
    """A deterministic reward in [0, 1] of the task and the episode number (low on average, so
    SPALP's regularisation switches on and off)."""
    u = SPACE.to_unit(task)
    progress = min(1.0, episode / 1500.0)
    return float(progress * np.exp(-10.0 * np.sum((u - 0.7) ** 2)) + 0.05 * math.sin(episode))


def build(kind: str, **kw: object) -> Teacher:
    if kind == "random":
        return RandomTeacher(SPACE, seed=kw.pop("seed", 5))
    options = {"fit_rate": 50, "seed": 5, **kw}
    if kind == "alp-gmm":
        return ALPGMM(SPACE, **options)
    return SPALP(SPACE, reward_range=(-0.1, 1.1), reward_bound=-0.6, **options)


def play(teacher: Teacher, start: int, n: int) -> np.ndarray:
    """Episodes ``start .. start + n - 1``; returns their tasks, shape (n, 2)."""
    tasks = np.empty((n, SPACE.dim))
    for i in range(n):
        tasks[i] = teacher.sample()
        teacher.update(tasks[i], reward(tasks[i], start + i))
    return tasks


def assert_same_teacher_state(a: Teacher, b: Teacher) -> None:
    assert a.n_episodes_ == b.n_episodes_
    assert a.rng_.bit_generator.state == b.rng_.bit_generator.state
    if isinstance(a, ALPGMM):
        assert isinstance(b, ALPGMM)
        np.testing.assert_array_equal(a.history_.tasks, b.history_.tasks)
        np.testing.assert_array_equal(a.history_.nn_rewards, b.history_.nn_rewards)
        assert a.fits_ == b.fits_ or _fits_equal_with_nan(a.fits_, b.fits_)
        assert (a.gmm_ is None) == (b.gmm_ is None)
        if a.gmm_ is not None:
            np.testing.assert_array_equal(a.gmm_.means, b.gmm_.means)
            np.testing.assert_array_equal(a.gmm_.covariances, b.gmm_.covariances)
            np.testing.assert_array_equal(a.gmm_.weights, b.gmm_.weights)
        assert a.metrics().keys() == b.metrics().keys()
        for key, value in a.metrics().items():
            assert value == b.metrics()[key] or (math.isnan(value) and math.isnan(b.metrics()[key]))
    if isinstance(a, SPALP):
        assert isinstance(b, SPALP)
        assert a.alpha_ == b.alpha_ and a.regularized_ == b.regularized_
        assert a.last_alpha_ == b.last_alpha_ or (
            math.isnan(a.last_alpha_) and math.isnan(b.last_alpha_)
        )


def _fits_equal_with_nan(fa: list[dict], fb: list[dict]) -> bool:
    return len(fa) == len(fb) and all(
        x.keys() == y.keys()
        and all(x[k] == y[k] or (math.isnan(x[k]) and math.isnan(y[k])) for k in x)
        for x, y in zip(fa, fb, strict=True)
    )


Resume = Callable[[Teacher, Path], Teacher]


def via_state_dict(teacher: Teacher, tmp_path: Path) -> Teacher:
    fresh = type(teacher)(SPACE, **teacher.get_params())
    fresh.load_state_dict(teacher.state_dict())
    return fresh


def via_file(teacher: Teacher, tmp_path: Path) -> Teacher:
    path = teacher.save(tmp_path / "teacher")
    assert path.suffix == ".npz" and path.is_file()
    return Teacher.load(path)


def via_file_concrete_class(teacher: Teacher, tmp_path: Path) -> Teacher:
    path = teacher.save(tmp_path / "teacher.npz")
    return type(teacher).load(path)


# Save points with fit_rate 50: in the bootstrap, right before / after the first and second fits,
# after several fits, and beyond 2048 episodes (several k-d trees of the neighbour forest in use).
@pytest.mark.parametrize("kind", ["random", "alp-gmm", "spalp"])
@pytest.mark.parametrize("k", [0, 20, 49, 50, 99, 100, 237])
@pytest.mark.parametrize("resume", [via_state_dict, via_file], ids=["state_dict", "file"])
def test_resume_bit_for_bit(kind: str, k: int, resume: Resume, tmp_path: Path) -> None:
    continuous = build(kind)
    play(continuous, 0, k)
    interrupted = build(kind)
    play(interrupted, 0, k)
    resumed = resume(interrupted, tmp_path)
    assert type(resumed) is type(continuous)
    assert_same_teacher_state(continuous, resumed)
    future_a = play(continuous, k, 300)
    future_b = play(resumed, k, 300)
    np.testing.assert_array_equal(future_a, future_b)
    assert_same_teacher_state(continuous, resumed)


@pytest.mark.parametrize("kind", ["alp-gmm", "spalp"])
def test_resume_bit_for_bit_after_2048_episodes(kind: str, tmp_path: Path) -> None:
    continuous = build(kind, fit_rate=250)
    play(continuous, 0, 2100)
    state = continuous.state_dict()
    resumed_dict = build(kind, fit_rate=250)
    resumed_dict.load_state_dict(state)
    resumed_file = Teacher.load(continuous.save(tmp_path / "big.npz"))
    future = play(continuous, 2100, 400)  # crosses the fits at 2250 and 2500
    np.testing.assert_array_equal(future, play(resumed_dict, 2100, 400))
    np.testing.assert_array_equal(future, play(resumed_file, 2100, 400))


def test_resume_sklearn_backend_and_concrete_class_load(tmp_path: Path) -> None:
    continuous = build("spalp", gmm_backend="sklearn")
    play(continuous, 0, 120)
    resumed = via_file_concrete_class(continuous, tmp_path)
    np.testing.assert_array_equal(play(continuous, 120, 100), play(resumed, 120, 100))


def test_resume_with_max_history_and_raw_units(tmp_path: Path) -> None:
    continuous = build("alp-gmm", max_history=70, normalize_tasks=False, bootstrap=30)
    play(continuous, 0, 130)
    resumed = via_file(continuous, tmp_path)
    np.testing.assert_array_equal(play(continuous, 130, 200), play(resumed, 130, 200))


def test_load_into_used_teacher_replaces_its_state() -> None:
    source = build("spalp")
    play(source, 0, 160)
    target = build("spalp")
    play(target, 500, 90)  # other history, other fits
    target.load_state_dict(source.state_dict())
    assert_same_teacher_state(source, target)
    np.testing.assert_array_equal(play(source, 160, 120), play(target, 160, 120))


def test_clip_warning_state_is_kept(tmp_path: Path) -> None:
    t = build("spalp")
    with pytest.warns(RuntimeWarning):
        t.update([1.0, 1.0], 5.0)  # above reward_range: clipped, warned
    resumed = via_file(t, tmp_path)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        resumed.update([1.0, 1.0], 5.0)  # already warned once for this teacher


def test_module_level_load(tmp_path: Path) -> None:
    t = build("alp-gmm")
    play(t, 0, 60)
    resumed = load(t.save(tmp_path / "t.npz"))
    assert isinstance(resumed, ALPGMM) and resumed.n_episodes_ == 60


# ---------------------------------------------------------------------- file format
def test_state_file_needs_no_pickle(tmp_path: Path) -> None:
    t = build("spalp")
    play(t, 0, 120)
    path = t.save(tmp_path / "s.npz")
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    assert all(a.dtype != object for a in arrays.values())
    meta = json.loads(arrays["__meta__"].tobytes().decode("utf-8"))
    assert meta["format_version"] == STATE_FORMAT_VERSION
    assert meta["class"] == "SPALP" and meta["teacher"] == "spalp"
    assert meta["task_space"]["names"] == ["height", "spacing"]
    assert arrays["tasks"].shape == (120, 2)
    # The in-memory state is JSON-able too (inf / nan encoded).
    json.dumps(t.state_dict()["meta"], allow_nan=False)


def test_save_is_atomic_and_overwrites(tmp_path: Path) -> None:
    t = build("alp-gmm")
    play(t, 0, 10)
    path = t.save(tmp_path / "x.npz")
    play(t, 10, 10)
    t.save(path)
    assert Teacher.load(path).n_episodes_ == 20
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.npz"]  # no temporary left behind


def saved(tmp_path: Path, kind: str = "alp-gmm", n: int = 60) -> Path:
    t = build(kind)
    play(t, 0, n)
    return t.save(tmp_path / f"{kind}.npz")


def rewrite(path: Path, change: Callable[[dict, dict], None]) -> Path:
    """Rewrite a state file after ``change(meta, arrays)`` edits it in place."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays.pop("__meta__").tobytes().decode("utf-8"))
    change(meta, arrays)
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode("utf-8"), np.uint8)
    out = path.with_name("edited.npz")
    np.savez(out, **arrays)
    return out


def test_corrupt_file(tmp_path: Path) -> None:
    path = tmp_path / "junk.npz"
    path.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(TeacherStateError, match="corrupt or truncated"):
        Teacher.load(path)


def test_truncated_file(tmp_path: Path) -> None:
    path = saved(tmp_path)
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 10, 30):
        short = tmp_path / f"short{cut}.npz"
        short.write_bytes(data[:cut])
        with pytest.raises(TeacherStateError, match="corrupt or truncated"):
            Teacher.load(short)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no teacher state file"):
        Teacher.load(tmp_path / "nothing.npz")


def test_npz_without_metadata(tmp_path: Path) -> None:
    path = tmp_path / "plain.npz"
    np.savez(path, tasks=np.zeros((3, 2)))
    with pytest.raises(TeacherStateError, match="not a spalp teacher state"):
        Teacher.load(path)


def test_corrupt_metadata(tmp_path: Path) -> None:
    path = tmp_path / "badmeta.npz"
    np.savez(path, __meta__=np.frombuffer(b"{not json", np.uint8))
    with pytest.raises(TeacherStateError, match="corrupt metadata"):
        Teacher.load(path)


def test_wrong_version(tmp_path: Path) -> None:
    def bump(meta: dict, arrays: dict) -> None:
        meta["format_version"] = STATE_FORMAT_VERSION + 1

    path = rewrite(saved(tmp_path), bump)
    with pytest.raises(
        TeacherStateError, match=f"format version {STATE_FORMAT_VERSION + 1} is not supported"
    ):
        Teacher.load(path)
    t = build("alp-gmm")
    state = t.state_dict()
    state["meta"]["format_version"] = 0
    with pytest.raises(TeacherStateError, match="version 0 is not supported"):
        t.load_state_dict(state)
    state["meta"]["format_version"] = 1  # neighbours of version 1 followed another tie order
    with pytest.raises(TeacherStateError, match="version 1 is not supported"):
        t.load_state_dict(state)


def test_missing_array_in_file(tmp_path: Path) -> None:
    path = rewrite(saved(tmp_path), lambda meta, arrays: arrays.pop("nn_rewards"))
    with pytest.raises(TeacherStateError, match="incomplete or malformed"):
        Teacher.load(path)


def test_inconsistent_arrays_in_file(tmp_path: Path) -> None:
    def shorten(meta: dict, arrays: dict) -> None:
        arrays["rewards"] = arrays["rewards"][:-1]

    with pytest.raises(TeacherStateError, match="inconsistent shapes"):
        Teacher.load(rewrite(saved(tmp_path), shorten))


def test_unknown_teacher_in_file(tmp_path: Path) -> None:
    def rename(meta: dict, arrays: dict) -> None:
        meta["teacher"] = "no-such-teacher"

    with pytest.raises(TeacherStateError, match="malformed"):
        Teacher.load(rewrite(saved(tmp_path), rename))


def test_not_a_state_dict() -> None:
    with pytest.raises(TeacherStateError, match="not a teacher state"):
        build("alp-gmm").load_state_dict({"arrays": {}})


def test_wrong_teacher_class(tmp_path: Path) -> None:
    alp = build("alp-gmm")
    play(alp, 0, 60)
    with pytest.raises(TeacherStateError, match="state is of a 'ALPGMM' teacher, cannot load it"):
        build("spalp").load_state_dict(alp.state_dict())
    with pytest.raises(TeacherStateError, match="RandomTeacher"):
        build("alp-gmm").load_state_dict(build("random").state_dict())
    path = alp.save(tmp_path / "alp.npz")
    with pytest.raises(TeacherStateError, match="holds a ALPGMM teacher, not a SPALP"):
        SPALP.load(path)
    with pytest.raises(TeacherStateError, match="not a RandomTeacher"):
        RandomTeacher.load(path)


def test_other_task_space() -> None:
    alp = build("alp-gmm")
    other = ALPGMM(TaskSpace([0.0, 0.0], [3.0, 7.0], names=["height", "spacing"]), fit_rate=50)
    with pytest.raises(TeacherStateError, match="state was saved for TaskSpace"):
        other.load_state_dict(alp.state_dict())
    renamed = ALPGMM(TaskSpace([0.0, 0.0], [3.0, 6.0]), fit_rate=50, seed=5)
    with pytest.raises(TeacherStateError, match="state was saved for"):
        renamed.load_state_dict(alp.state_dict())


@pytest.mark.parametrize(
    "options",
    [{"fit_rate": 60}, {"seed": 6}, {"random_ratio": 0.3}, {"bootstrap": 80}, {"k_range": (2, 5)}],
)
def test_other_params(options: dict) -> None:
    alp = build("alp-gmm")
    with pytest.raises(TeacherStateError, match="saved with parameters"):
        build("alp-gmm", **options).load_state_dict(alp.state_dict())


def test_other_spalp_bound() -> None:
    sp = build("spalp")
    other = SPALP(SPACE, reward_range=(-0.1, 1.1), reward_bound=-0.5, fit_rate=50, seed=5)
    with pytest.raises(TeacherStateError, match="saved with parameters"):
        other.load_state_dict(sp.state_dict())


def test_bad_zip_member_is_reported(tmp_path: Path) -> None:
    # A valid zip whose member is not a .npy array.
    path = tmp_path / "zip.npz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("__meta__.npy", b"garbage")
    with pytest.raises(TeacherStateError, match="are not arrays"):
        Teacher.load(path)


def test_failed_load_leaves_teacher_unchanged():
    from spalp import TaskSpace
    from spalp.teachers import TeacherStateError, make

    space = TaskSpace([0, 0], [1, 1])
    teacher = make("alp-gmm", space, fit_rate=50, seed=3)
    for _ in range(120):
        task = teacher.sample()
        teacher.update(task, float(task[0]))
    before = teacher.state_dict()
    bad = teacher.state_dict()
    bad["arrays"]["rewards"] = bad["arrays"]["rewards"][:-1]  # inconsistent shapes
    with pytest.raises(TeacherStateError):
        teacher.load_state_dict(bad)
    after = teacher.state_dict()
    assert after["meta"] == before["meta"]
    for key, value in before["arrays"].items():
        np.testing.assert_array_equal(after["arrays"][key], value)
