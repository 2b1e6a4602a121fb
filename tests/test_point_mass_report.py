"""scripts/point_mass_report.py on a tiny synthetic sweep: every number point_mass.md quotes."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest
from scipy.stats import fisher_exact

from spalp.records.files import checkpoint_file, write_csv, write_json
from spalp.rl.profiles import _POINT_MASS_SPDL, POINT_MASS_TASK_SPACE
from spalp.teachers import make

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "point_mass_report.py"
COLUMNS = ["step", "success_rate_target", "success_rate_uniform",
           "mean_discounted_return_target", "mean_discounted_return_uniform"]  # fmt: skip


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("point_mass_report", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


def _run(root: Path, teacher: str, seed: int, rows: list[list[float]]) -> None:
    run = root / "runs" / f"{teacher}-{seed}"
    train = run / "train"
    train.mkdir(parents=True)
    write_json(run / "config.json", {"kind": "point-mass", "teacher": {"name": teacher},
                                     "seed": seed, "episodes": 40, "labels": {"teacher": teacher}})
    write_json(run / "summary.json", {"final_step": 40})
    write_json(train / "run.json", {"teacher": teacher, "seed": seed, "steps": 40})
    write_csv(train / "evaluation.csv", COLUMNS, rows)
    if teacher == "spdl":
        state = make("spdl", POINT_MASS_TASK_SPACE, seed=seed, **_POINT_MASS_SPDL)
        (train / "checkpoints").mkdir()
        state.save(train / "checkpoints" / checkpoint_file("teacher", 40))


@pytest.mark.filterwarnings("ignore:Precision loss:RuntimeWarning")  # Welch on constant groups
def test_report_prints_every_number_the_document_quotes(script, tmp_path):
    # step, target success %, uniform success %, target return, uniform return
    for seed in range(3):
        _run(tmp_path, "random", seed, [[20, 0, 50, 0.6, 6.5], [40, 0, 60 + seed, 0.7, 7.0]])
        _run(tmp_path, "alp-gmm", seed, [[20, 0, 55, 0.7, 6.8], [40, 0, 70, 0.8 + seed, 7.2]])
    _run(tmp_path, "spdl", 0, [[20, 0, 10, 0.5, 5.9], [40, 0, 15, 0.6, 6.0]])
    _run(tmp_path, "spdl", 1, [[20, 40, 12, 4.0, 6.0], [40, 98, 14, 9.1, 6.1]])
    _run(tmp_path, "spdl", 2, [[20, 20, 11, 3.0, 6.0], [40, 96, 16, 9.0, 6.2]])
    out = tmp_path / "report"
    assert script.main([str(tmp_path), "--out", str(out), "--no-plot"]) == 0
    text = (out / "report.md").read_text()
    # the report as before, first
    assert "| spdl | 3 | 6.23 [" in text and "| alp-gmm - spdl |" in text
    # every run: final target / uniform numbers and the highest target success anywhere
    assert "| random | 2 | 2 | 0.70 | 0.0 | 0.0 | 7.00 | 62.0 |" in text
    assert "| spdl | 1 | 2 | 9.10 | 98.0 | 98.0 | 6.10 | 14.0 |" in text
    # per teacher: uniform success, runs solving the target, runs with any target success
    assert "| spdl | 3 | 15.0 [" in text and text.count("| 0 | 0 |") == 2
    assert "| 2 | 2 |" in text  # spdl: 2 solving runs, 2 with any success
    # the post-hoc look: Fisher's test as if named in advance, and with the selection
    fisher = fisher_exact([[2, 1], [0, 6]]).pvalue
    assert fisher == pytest.approx(math.comb(3, 2) / math.comb(9, 2))
    assert f"p = {fisher:.3g}" in text
    assert f"{3 * math.comb(3, 2) / math.comb(9, 2):.3g}." in text  # 0.25
    assert "Pairs whose 95 % interval excludes 0" in text
    # SPDL's distribution at its last checkpoint: the initial one here (nothing learned)
    assert "| spdl | 0 | 40 | (0.00, 4.25, 2.00) |" in text
    assert "KL to target" in text and "alpha" in text


def test_no_solving_run_is_said(script, tmp_path):
    for seed in range(2):
        _run(tmp_path, "random", seed, [[40, 0, 60, 0.7 + seed, 7.0]])
    out = tmp_path / "report"
    assert script.main([str(tmp_path), "--out", str(out), "--no-plot"]) == 0
    assert "No run solves the target." in (out / "report.md").read_text()


def test_collect_reads_an_sb3_runs_teacher_from_its_last_checkpoint(tmp_path):
    from spalp.experiments.data import read_curves, write_data
    from spalp.experiments.point_mass_report import collect, run_table

    _run(tmp_path, "random", 0, [[20, 0, 50, 0.6, 6.5], [40, 0, 60, 0.7, 7.0]])
    _run(tmp_path, "spdl", 1, [[20, 40, 12, 4.0, 6.0], [40, 30, 14, 3.1, 6.1]])
    ckpt = tmp_path / "runs" / "spdl-1" / "train" / "checkpoints"
    write_json(ckpt / "state_40.json", {"step": 40, "teacher_episodes": 0,
                                        "model": "teacher_40.npz", "teacher": "teacher_40.npz"})
    write_json(ckpt / "latest.json", {"step": 40, "state": "state_40.json"})
    rows, points = collect(tmp_path)
    spdl = next(r for r in rows if r["teacher_name"] == "spdl")
    assert spdl["teacher_mean_gate_position"] == pytest.approx(0.0)  # the initial distribution
    assert spdl["teacher_kl_to_target"] > 0
    assert not any(k.startswith("teacher_") and k not in ("teacher_name", "teacher_options")
                   for k in next(r for r in rows if r["teacher_name"] == "random"))
    write_data(tmp_path / "data", "pm", rows, points)
    table = run_table(rows, read_curves(tmp_path / "data" / "pm_curves.csv", "target_success"))
    assert table[2] == "| random | 0 | 0.70 | 0 | 0 | 60 | - | - | - | - |"
    assert table[3].startswith("| spdl | 1 | 3.10 | 30 | 40 | 14 | 0 | 4.25 |")  # highest: 40


def test_an_sb3_run_without_a_complete_checkpoint_has_no_teacher_metrics(tmp_path):
    from spalp.experiments.point_mass_report import collect

    _run(tmp_path, "spdl", 0, [[40, 0, 15, 0.6, 6.0]])  # a teacher file, no latest.json
    (row,), _ = collect(tmp_path)
    assert "teacher_kl_to_target" not in row
