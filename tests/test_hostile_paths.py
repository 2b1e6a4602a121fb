"""Hostile labels and directories: nothing outside a sweep's ``--out`` is ever touched."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spalp.cli import main
from spalp.experiments import toy  # noqa: F401 (registers the toy run kind)
from spalp.experiments.runs import RunSpec, run_dir_under
from spalp.experiments.sweep import run_sweep

BASE = {"kind": "toy", "env": {"dims": 2}, "teacher": {"name": "random"}, "seed": 0,
        "episodes": 100}  # fmt: skip


def _spec(env_label: str, teacher_label: str) -> RunSpec:
    return RunSpec.from_dict({**BASE, "labels": {"env": env_label, "teacher": teacher_label}})


def _tree(root: Path) -> dict[str, str]:
    """Every file below ``root`` with a hash of its content."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


HOSTILE = ["..", ".", "../..", "../../etc", "/", "/tmp/x", "a/../../b", "", "...", "~", "\x00",
           "seed0/..", "..\\..", "a" * 300]  # fmt: skip
label_text = st.one_of(st.sampled_from(HOSTILE), st.text(max_size=40))


@settings(max_examples=300, deadline=None)
@given(env=label_text, teacher=label_text)
def test_every_label_either_is_refused_or_stays_inside(tmp_path_factory, env, teacher):
    root = tmp_path_factory.getbasetemp() / "root" / "runs"
    try:
        spec = _spec(env, teacher)
        run_dir = run_dir_under(root, spec)
    except ValueError as exc:
        assert "label" in str(exc) or "outside" in str(exc)
        return
    resolved = run_dir.resolve()
    assert root.resolve() in resolved.parents
    assert len(resolved.relative_to(root.resolve()).parts) == 3  # env / teacher / seed<N>


@pytest.mark.parametrize("label", ["..", ".", "..."])
def test_dot_labels_are_refused_with_the_label_named(label):
    with pytest.raises(ValueError, match="cannot name a run directory"):
        _ = _spec(label, "random").relpath
    with pytest.raises(ValueError, match="cannot name a run directory"):
        _ = _spec("env", label).relpath


def test_the_issue_reproduction_touches_nothing_outside_out(tmp_path, capsys):
    """``name = ".."`` and ``label = ".."`` once made the runner rmtree ``<out>/../../seed0``."""
    box = tmp_path / "box"
    (box / "seed0").mkdir(parents=True)
    (box / "seed0" / "important.txt").write_text("precious\n")
    (box / "out" / "runs").mkdir(parents=True)
    cfg = tmp_path / "esc.toml"
    cfg.write_text(
        'kind = "toy"\nname = ".."\nlength = 2000\nseeds = [0]\n'
        'teachers = [{name = "random", label = ".."}]\n'
    )
    before = _tree(tmp_path)
    rc = main(["sweep", str(cfg), "--out", str(box / "out"), "--quiet"])
    assert rc != 0
    assert "'..'" in capsys.readouterr().err
    assert _tree(tmp_path) == before  # not even sweep.json or a lock file


def test_a_symlink_out_of_the_runs_folder_is_refused(tmp_path):
    """A run directory reached through a symbolic link that leaves ``runs/`` is not written."""
    outside = tmp_path / "outside"
    (outside / "random" / "seed0").mkdir(parents=True)
    (outside / "random" / "seed0" / "keep.txt").write_text("keep\n")
    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    os.symlink(outside, out / "runs" / "env")
    before = _tree(outside)
    with pytest.raises(ValueError, match="outside"):
        run_sweep([_spec("env", "random")], out, jobs=1, progress=False)
    assert _tree(outside) == before
    assert not (out / "sweep.json").exists()
