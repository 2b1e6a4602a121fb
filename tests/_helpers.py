"""Helpers shared by several test modules (imported as ``from _helpers import ...``)."""

from __future__ import annotations

import argparse
import csv
import io
import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def assert_png(path: Path) -> None:
    """``path`` is a non-trivial PNG file."""
    assert path.is_file(), path
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 5000, (path, len(data))


def write_csv(path: Path, header: list[str], rows: list[list[object]]) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def rl_cli(*argv: str) -> int:
    """Run ``spalp train`` / ``spalp evaluate`` through their own parsers, with the library's
    log on stderr as under ``spalp``; the exit code."""
    from spalp.cli import _library_log_on_stderr
    from spalp.rl.cli import add_evaluate_parser, add_train_parser

    parser = argparse.ArgumentParser(prog="spalp")
    sub = parser.add_subparsers(dest="command", required=True)
    add_train_parser(sub)
    add_evaluate_parser(sub)
    try:
        args = parser.parse_args(list(argv))
    except SystemExit as exc:  # a bad flag: argparse printed why, as under `spalp`
        return exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    with _library_log_on_stderr():
        return args.func(args)


#: A training config small enough for tests (tiny networks, short episodes, two test tasks).
TINY_TRAIN_CONFIG = """
[sac]
buffer_size = 5000
batch_size = 32
learning_starts = 200
net_arch = [16, 16]
device = "cpu"

[teacher]
fit_rate = 10

[env]
max_episode_steps = 60

[evaluation]
n_tasks = 2
max_episode_steps = 40
"""


# ---------------------------------------------------------------- editing teacher state files
#: An edit of a state file's (metadata, arrays), in place.
StateEdit = Callable[[dict[str, Any], dict[str, np.ndarray]], None]


def members(data: bytes) -> dict[str, bytes]:
    """The members of a zip archive (a state file), by name."""
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return {info.filename: archive.read(info) for info in archive.infolist()}


def zipped(content: dict[str, bytes]) -> bytes:
    """An archive of ``content`` with valid checksums (whatever the members hold)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in content.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def flip_member_bit(content: dict[str, bytes], rng: np.random.Generator) -> bytes:
    """``content`` re-zipped (valid checksums) with one random bit of one random member flipped."""
    name = list(content)[int(rng.integers(len(content)))]
    raw = bytearray(content[name])
    pos = int(rng.integers(len(raw)))
    raw[pos] ^= 1 << int(rng.integers(8))
    return zipped({**content, name: bytes(raw)})


def rewrite_state(path: Path, edit: StateEdit) -> Path:
    """A copy of the state file ``path`` (``edited.npz`` beside it) with ``edit`` applied."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays.pop("__meta__").tobytes().decode("utf-8"))
    edit(meta, arrays)
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode("utf-8"), np.uint8)
    out = path.with_name("edited.npz")
    np.savez(out, **arrays)
    return out


def edit_scalar(name: str, value: Any) -> StateEdit:
    """A :data:`StateEdit` setting ``meta["scalars"][name] = value``."""

    def edit(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        meta["scalars"][name] = value

    return edit


def assert_same_state(a: Any, b: Any) -> None:
    """Teachers ``a`` and ``b`` have the same state, bit for bit (metadata, array dtypes, bytes)."""
    sa, sb = a.state_dict(), b.state_dict()
    assert json.dumps(sa["meta"], sort_keys=True) == json.dumps(sb["meta"], sort_keys=True)
    assert sa["arrays"].keys() == sb["arrays"].keys()
    for key, value in sa["arrays"].items():
        assert value.dtype == sb["arrays"][key].dtype, key
        assert value.tobytes() == sb["arrays"][key].tobytes(), key


def assert_edit_refused(path: Path, edit: StateEdit, match: str, used: Any) -> None:
    """The state file ``path`` loads, its ``edit``ed copy is refused (``TeacherStateError``
    matching ``match``) by ``Teacher.load`` and by ``used.load_state_dict``, which leaves the
    teacher ``used`` exactly as it was."""
    import pytest

    from spalp.teachers import Teacher, TeacherStateError

    Teacher.load(rewrite_state(path, lambda m, a: None))  # the control loads
    edited = rewrite_state(path, edit)
    with pytest.raises(TeacherStateError, match=match):
        Teacher.load(edited)
    before = used.state_dict()
    with pytest.raises(TeacherStateError):
        used.load_state_dict(Teacher.read_state(edited))
    after = used.state_dict()
    assert json.dumps(after["meta"]) == json.dumps(before["meta"])
    assert after["arrays"].keys() == before["arrays"].keys()
    for key, value in before["arrays"].items():
        np.testing.assert_array_equal(after["arrays"][key], value)


def edit_array(name: str, change: Callable[[np.ndarray], np.ndarray]) -> Callable[..., None]:
    def edit(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        arrays[name] = change(arrays[name].copy())

    return edit

def put_value(index: Any, value: Any) -> Callable[[np.ndarray], np.ndarray]:
    def change(a: np.ndarray) -> np.ndarray:
        a[index] = value
        return a

    return change
