"""Batches of jax-ppo runs (spalp.rl.jax_runs): records, batch independence, resume, refusals."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jax")
pytest.importorskip("optax")

from spalp.rl.jax_ppo import PPOConfig
from spalp.rl.jax_runs import JaxRun, train_runs

CFG = PPOConfig(n_steps=64, n_minibatches=2, n_epochs=1)
FILES = ("evaluation.csv", "training.csv", "fits.csv", "summary.json", "teacher_state.npz")


def _train(out: Path, runs: list[tuple[str, int]], steps: int, **kw) -> list[Path]:
    specs = [JaxRun(t, s, out / f"{t}-s{s}") for t, s in runs]
    kw.setdefault("width", 3)
    return train_runs(specs, steps=steps, eval_every=128, config=CFG, progress=False, **kw)


def _digest(run_dir: Path) -> dict[str, str]:
    return {name: hashlib.sha256((run_dir / name).read_bytes()).hexdigest() for name in FILES}


def _tree(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}  # fmt: skip


@pytest.fixture(scope="module")
def straight(tmp_path_factory) -> Path:
    """random s0, spdl s0, alp-gmm s1 in one batch of 3, 512 steps (8 iterations), uninterrupted."""
    out = tmp_path_factory.mktemp("straight")
    _train(out, [("random", 0), ("spdl", 0), ("alp-gmm", 1)], 512)
    return out


def test_run_directory_in_the_records_format(straight: Path) -> None:
    from spalp.records import read_run

    run = straight / "spdl-s0"
    record = read_run(run)
    assert record.kind == "point-mass" and record.teacher == "spdl" and record.seed == 0
    settings = json.loads((run / "run.json").read_text())
    assert settings["algo"] == "jax-ppo" and settings["width"] == 3 and settings["steps"] == 512
    rows = (run / "evaluation.csv").read_text().splitlines()
    assert rows[0] == ("step,success_rate_target,success_rate_uniform,"
                       "mean_discounted_return_target,mean_discounted_return_uniform")  # fmt: skip
    assert [int(r.split(",")[0]) for r in rows[1:]] == [128, 256, 384, 512]
    assert len((run / "training.csv").read_text().splitlines()) == 1 + 8
    summary = json.loads((run / "summary.json").read_text())
    assert summary["algo"] == "jax-ppo" and summary["final_step"] == 512
    test_set = json.loads((run / "test_set.json").read_text())
    assert [len(v) for v in test_set["sets"].values()] == [50, 50]


def test_every_finished_episode_reaches_the_teacher(straight: Path) -> None:
    from spalp.teachers import Teacher

    for name in ("random-s0", "spdl-s0", "alp-gmm-s1"):
        teacher = Teacher.load(straight / name / "teacher_state.npz")
        rows = np.loadtxt(straight / name / "training.csv", delimiter=",", skiprows=1)
        assert teacher.n_episodes_ == int(rows[:, 1].sum()) > 0


def test_a_run_does_not_depend_on_its_batch_mates(straight: Path, tmp_path: Path) -> None:
    """spdl s0 with other runs beside it (same width) gives the same files as with none."""
    _train(tmp_path, [("spdl", 0)], 512)
    assert _digest(tmp_path / "spdl-s0") == _digest(straight / "spdl-s0")
    _train(tmp_path / "b", [("riac", 5), ("covar-gmm", 2), ("spdl", 0)], 512)
    assert _digest(tmp_path / "b" / "spdl-s0") == _digest(straight / "spdl-s0")


def test_a_growing_queue_keeps_runs_independent_of_their_batch_mates(tmp_path: Path) -> None:
    """With one task queued per rollout every run's queue grows, each by its own needs: a run's
    files are the same alone and beside others whose queues grow otherwise."""
    import dataclasses

    cfg = dataclasses.replace(CFG, n_steps=256, n_minibatches=4, task_queue=1)
    kw = {"steps": 512, "eval_every": 256, "config": cfg, "progress": False, "width": 3}
    train_runs([JaxRun("random", 0, tmp_path / "a" / "r")], **kw)
    b = tmp_path / "b"
    train_runs([JaxRun("alp-gmm", 1, b / "x"), JaxRun("random", 0, b / "r"),
                JaxRun("spdl", 2, b / "y")], **kw)  # fmt: skip
    assert _digest(tmp_path / "a" / "r") == _digest(b / "r")
    rows = np.loadtxt(tmp_path / "a" / "r" / "training.csv", delimiter=",", skiprows=1)
    assert rows[:, 1].max() > 1  # a rollout ended more than one episode: its queue grew


def test_resume_equals_the_uninterrupted_runs(straight: Path, tmp_path: Path) -> None:
    runs = [("random", 0), ("spdl", 0), ("alp-gmm", 1)]
    _train(tmp_path, runs, 256)
    _train(tmp_path, runs, 512, resume=True)
    for t, s in runs:
        assert _digest(tmp_path / f"{t}-s{s}") == _digest(straight / f"{t}-s{s}")


def test_a_batch_killed_between_checkpoints_resumes_from_the_common_one(
    straight: Path, tmp_path: Path
) -> None:
    """One run got its step-384 checkpoint, the others not: all go on from step 256."""
    runs = [("random", 0), ("spdl", 0), ("alp-gmm", 1)]
    _train(tmp_path, runs, 384)
    for t, s in runs[1:]:
        ckpt = tmp_path / f"{t}-s{s}" / "checkpoints"
        for kind in ("state_384.json", "student_384.npz", "teacher_384.npz"):
            (ckpt / kind).unlink()
    for t, s in runs:
        (tmp_path / f"{t}-s{s}" / "summary.json").unlink()
    _train(tmp_path, runs, 512, resume=True)
    for t, s in runs:
        assert _digest(tmp_path / f"{t}-s{s}") == _digest(straight / f"{t}-s{s}")


def test_a_complete_batch_is_left_as_it_is(straight: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(straight, copy)
    before = _tree(copy)
    _train(copy, [("random", 0), ("spdl", 0), ("alp-gmm", 1)], 512, resume=True)
    after = _tree(copy)
    assert before == after


@pytest.mark.parametrize(
    ("change", "message"),
    [({"width": 2}, "width"), ({"teacher_value": "return"}, "teacher_value")],
)
def test_resume_refuses_other_settings(straight: Path, tmp_path: Path, change, message) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(straight / "spdl-s0", copy / "spdl-s0")
    before = _tree(copy)
    with pytest.raises(ValueError, match=message):
        _train(copy, [("spdl", 0)], 1024, resume=True, **change)
    assert _tree(copy) == before


def test_a_fresh_run_refuses_a_directory_with_a_run(straight: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(straight / "random-s0", copy / "random-s0")
    with pytest.raises(ValueError, match="already holds a run"):
        _train(copy, [("random", 0)], 512)


@pytest.mark.parametrize("damage", ["truncate", "shape", "nan", "state"])
def test_a_damaged_checkpoint_is_refused_and_nothing_changes(
    straight: Path, tmp_path: Path, damage: str
) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(straight / "spdl-s0", copy / "spdl-s0")
    ckpt = copy / "spdl-s0" / "checkpoints"
    student = ckpt / "student_512.npz"
    if damage == "truncate":
        student.write_bytes(student.read_bytes()[:100])
    elif damage in ("shape", "nan"):
        with np.load(student) as archive:
            arrays = dict(archive)
        name = next(k for k, v in arrays.items() if k.startswith("leaf_") and v.dtype.kind == "f")
        leaf = arrays[name]
        arrays[name] = leaf[:1] if damage == "shape" else np.full_like(leaf, np.nan)
        np.savez(student, **arrays)
    else:
        (ckpt / "state_512.json").write_text('{"algo": "ppo"}')
    for name in ("state_384.json", "student_384.npz", "teacher_384.npz"):
        (ckpt / name).unlink()
    (copy / "spdl-s0" / "summary.json").unlink()
    before = _tree(copy)
    with pytest.raises(ValueError, match="checkpoint"):
        _train(copy, [("spdl", 0)], 1024, resume=True)
    assert _tree(copy) == before


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"eval_every": 100}, "multiple"), ({"width": 0}, "width"), ({"width": True}, "width"),
     ({"teacher_value": "critics"}, "teacher_value"), ({"steps": "512"}, "steps")],
)  # fmt: skip
def test_bad_arguments_are_refused(tmp_path: Path, kwargs, message) -> None:
    args = {"steps": 512, "eval_every": 128, "config": CFG, "progress": False, **kwargs}
    with pytest.raises(ValueError, match=message):
        train_runs([JaxRun("random", 0, tmp_path / "r")], **args)
    assert not (tmp_path / "r").exists()


def test_two_runs_cannot_share_a_directory(tmp_path: Path) -> None:
    runs = [JaxRun("random", 0, tmp_path / "r"), JaxRun("spdl", 1, tmp_path / "r")]
    with pytest.raises(ValueError, match="share a run directory"):
        train_runs(runs, steps=128, eval_every=128, config=CFG, progress=False)


# --------------------------------------------------------------------------- the commands
def _spalp(*args: str) -> int:
    from spalp.cli import main

    return main([str(a) for a in args])


def test_reproduce_point_mass_writes_data_and_report_and_resumes(tmp_path: Path, capsys) -> None:
    args = ("reproduce", "point-mass", "--teachers", "random", "spdl", "--n-seeds", "1",
            "--first-seed", "3", "--iterations", "2", "--eval-every", "1", "--width", "2",
            "--out", tmp_path, "--no-plots", "--quiet")  # fmt: skip
    assert _spalp(*args) == 0
    out = capsys.readouterr().out
    assert "final_target_return" in out and "spdl - random (primary)" in out
    from spalp.experiments.data import read_data

    rows = read_data(tmp_path / "data" / "point_mass_jax.csv")
    assert sorted((r["teacher"], r["seed"]) for r in rows) == [("random", 3), ("spdl", 3)]
    assert all(r["budget"] == 4096 and r["solved"] in (0.0, 1.0) for r in rows)
    runs = _tree(tmp_path / "runs")
    assert _spalp(*args) == 0  # complete: nothing retrained
    assert _tree(tmp_path / "runs") == runs


def test_train_jax_ppo_from_the_command_line(tmp_path: Path, capsys) -> None:
    config = tmp_path / "tiny.toml"
    config.write_text("[ppo]\nn_steps = 64\nbatch_size = 32\nn_epochs = 1\n")
    base = ("train", "point-mass", "--teacher", "alp-gmm", "--algo", "jax-ppo", "--steps", "128",
            "--eval-every", "64", "--config", config, "--no-progress")  # fmt: skip
    assert _spalp(*base, "--out", tmp_path / "run") == 0
    assert "final evaluation (step 128)" in capsys.readouterr().out
    settings = json.loads((tmp_path / "run" / "run.json").read_text())
    assert settings["ppo"]["n_steps"] == 64 and settings["ppo"]["n_minibatches"] == 2
    assert _spalp(*base, "--out", tmp_path / "run", "--resume", "--steps", "256") == 0


@pytest.mark.parametrize(
    ("extra", "config", "message"),
    [((), "[sac]\nlearning_rate = 0.1\n", "no meaning for the jax-ppo"),
     ((), "[ppo]\nactivation = 'relu'\n", "tanh"),
     ((), "[evaluation]\nn_tasks = 5\n", "reads only seed"),
     (("--vec-env", "subproc"), "", "SB3 students"),
     (("--eval-every", "100"), "", "multiple"),
     (("--resume",), "", "cannot resume")],
)  # fmt: skip
def test_train_jax_ppo_refusals(tmp_path: Path, capsys, extra, config, message) -> None:
    path = tmp_path / "c.toml"
    path.write_text(config)
    args = ["train", "point-mass", "--teacher", "random", "--algo", "jax-ppo", "--steps", "2048",
            "--eval-every", "2048", "--out", tmp_path / "run", "--no-progress"]  # fmt: skip
    if config:
        args += ["--config", path]
    assert _spalp(*args, *extra) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_jax_ppo_trains_the_point_mass_only(tmp_path: Path, capsys) -> None:
    args = ("train", "stump-tracks", "--teacher", "random", "--algo", "jax-ppo", "--steps",
            "2048", "--eval-every", "2048", "--out", tmp_path / "run")  # fmt: skip
    assert _spalp(*args) == 2
    assert "point-mass profile only" in capsys.readouterr().err
