"""The records layer: every run kind holds the same record files, readable through one reader."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

from spalp.experiments import toy  # noqa: F401 (registers the toy run kind)
from spalp.experiments.config import sweep_config
from spalp.experiments.sweep import run_sweep
from spalp.records import (
    FITS,
    FORMAT,
    FORMAT_VERSION,
    MIXTURES,
    SUMMARY,
    RecordsFormatError,
    check_format,
    checkpoint_file,
    checkpoint_steps,
    parse_teacher_label,
    read_run,
    teacher_label,
    write_json,
)

#: The record files every run with a fitting teacher holds, whatever its kind.
COMMON = {FORMAT, SUMMARY, FITS, MIXTURES}


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("toy")
    cfg = {"kind": "toy", "length": 600, "seeds": [0],
           "teachers": [{"name": "spalp", "reward_bound": -0.3}]}  # fmt: skip
    assert run_sweep(sweep_config(cfg).specs, out, jobs=1, progress=False).ok
    return next((out / "runs").glob("*/*/seed0"))


@pytest.fixture(scope="module")
def rl_run(tmp_path_factory):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("Box2D")
    from spalp.rl.train import train

    config = {"sac": {"buffer_size": 500, "batch_size": 16, "learning_starts": 100,
                      "net_arch": [8], "device": "cpu"},
              "teacher": {"fit_rate": 5}, "env": {"max_episode_steps": 40},
              "evaluation": {"n_tasks": 2, "max_episode_steps": 20}}  # fmt: skip
    out = tmp_path_factory.mktemp("rl") / "run"
    train("stump-tracks", "spalp", steps=600, eval_every=300, out=out, config=config,
          reward_bound=-0.2, progress=False)  # fmt: skip
    return out


def test_toy_and_rl_runs_hold_the_same_record_files(toy_run, rl_run):
    for run_dir in (toy_run, rl_run):
        assert COMMON <= {p.name for p in run_dir.iterdir()}, run_dir
        assert check_format(run_dir) == FORMAT_VERSION
        run = read_run(run_dir)
        fits, mixtures = run.fits(), run.mixtures()
        assert fits is not None and mixtures is not None
        assert len(mixtures.snapshots) == fits["episode"].size > 0
        assert np.array_equal(mixtures.episodes, fits["episode"].astype(int))
        assert {"alpha", "regularized", "mean_reward"} <= set(fits)  # SPALP's columns
        assert mixtures.task_space.names == run_space_names(run)


def run_space_names(run):
    return ("x0", "x1") if run.kind == "toy" else ("stump_height", "obstacle_spacing")


def test_read_run_of_each_kind(toy_run, rl_run):
    toy_record, rl_record = read_run(toy_run), read_run(rl_run)
    assert (toy_record.source, toy_record.kind, toy_record.teacher) == (
        "sweep", "toy", "spalp(rb=-0.3)",
    )  # fmt: skip
    assert (rl_record.source, rl_record.kind, rl_record.teacher) == (
        "train", "stump-tracks", "spalp(rb=-0.2)",
    )  # fmt: skip
    x, y, name = rl_record.curve()
    assert name == "environment steps" and x.tolist() == [300.0, 600.0] and y.size == 2
    assert rl_record.summary["final_step"] == 600 and rl_record.summary["n_evaluations"] == 2


def test_spalp_results_reads_a_training_directory(rl_run, capsys):
    from spalp.cli import main

    assert main(["results", str(rl_run)]) == 0
    out = capsys.readouterr().out
    assert "| stump-tracks | stump-tracks | spalp(rb=-0.2) |" in out
    assert "1 runs: 1 finished" in out


def test_saved_files_are_0644_under_umask_022(tmp_path):
    old = os.umask(0o022)
    try:
        path = write_json(tmp_path / "x.json", {"a": float("inf")})
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert json.loads(path.read_text()) == {"a": "inf"}  # the one JSON convention


def test_a_newer_format_is_refused_with_a_clear_error(tmp_path):
    write_json(tmp_path / FORMAT, {"format_version": FORMAT_VERSION + 1, "kind": "toy"})
    with pytest.raises(RecordsFormatError, match="upgrade spalp"):
        read_run(tmp_path)
    (tmp_path / FORMAT).write_text("{broken")
    with pytest.raises(RecordsFormatError, match="damaged"):
        check_format(tmp_path)
    (tmp_path / FORMAT).unlink()
    assert check_format(tmp_path) == 0  # written before format.json: still read


def test_checkpoint_names_and_steps(tmp_path):
    for step in (500, 1500, 1000):
        (tmp_path / checkpoint_file("teacher", step)).write_bytes(b"")
    (tmp_path / "teacher_x.npz").write_bytes(b"")
    (tmp_path / "teacher_7.zip").write_bytes(b"")
    assert [s for s, _ in checkpoint_steps(tmp_path, "teacher")] == [500, 1000, 1500]
    with pytest.raises(ValueError, match="checkpoint kind"):
        checkpoint_file("policy", 1)


@pytest.mark.parametrize("options,label", [({"reward_bound": -0.4}, "spalp(rb=-0.4)"),
                                           ({}, "spalp"), ({"reward_bound": None}, "spalp")])
def test_teacher_labels_round_trip(options, label):
    assert teacher_label("spalp", options) == label
    name, rb = parse_teacher_label(label)
    assert name == "spalp" and rb == options.get("reward_bound")
    assert parse_teacher_label("alp-gmm") == ("alp-gmm", None)


def test_a_training_records_its_test_tasks_and_spalp_plot_draws_them(rl_run, tmp_path):
    pytest.importorskip("matplotlib")
    from spalp.plots import plot_dir
    from spalp.rl.test_sets import load_test_set

    data = read_run(rl_run).test_set()
    assert data["metric"] == "mastery" and data["threshold"] == 230.0
    original, _ = load_test_set("stump_tracks_original_test_set.json")
    assert np.array_equal(data["sets"]["test"], original[:2])  # [evaluation] n_tasks = 2
    written = {p.name for p in plot_dir(rl_run, tmp_path)}
    assert {"eval_curve.png", "test_tasks.png", "mixtures.png", "alpha.png"} <= written
