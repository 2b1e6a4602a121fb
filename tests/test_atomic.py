"""Atomic writes: whole files only, with the mode the umask gives an ordinary file."""

from __future__ import annotations

import os
import stat

import pytest

from spalp import TaskSpace
from spalp._atomic import atomic_write_bytes
from spalp.teachers import make


@pytest.fixture
def umask():
    """Set a umask for one test and restore the old one."""
    old = os.umask(0o022)
    yield os.umask
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.parametrize("mask,mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_respect_the_umask(tmp_path, umask, mask, mode):
    umask(mask)
    path = atomic_write_bytes(tmp_path / "f.bin", b"data")
    assert path.read_bytes() == b"data" and _mode(path) == mode
    atomic_write_bytes(path, b"other")  # replacing keeps the umask's mode too
    assert path.read_bytes() == b"other" and _mode(path) == mode
    assert [p.name for p in tmp_path.iterdir()] == ["f.bin"]  # no temporary file left


def test_a_saved_teacher_file_is_0644_under_umask_022(tmp_path, umask):
    umask(0o022)
    teacher = make("alp-gmm", TaskSpace([0, 0], [1, 1]), seed=0)
    path = teacher.save(tmp_path / "teacher.npz")
    assert _mode(path) == 0o644


def test_a_failed_write_leaves_the_old_file(tmp_path, monkeypatch):
    path = atomic_write_bytes(tmp_path / "f.bin", b"old")

    def broken_fsync(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_bytes(path, b"new")
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.bin"]
