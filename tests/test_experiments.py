"""The experiment runner: run directories, resume, sweeps through the CLI, Table 1 report."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from spalp.cli import main
from spalp.experiments import toy  # noqa: F401  (registers the "toy" run kind)
from spalp.experiments.config import merge_toy_config, toy_specs
from spalp.experiments.results import aggregate_rows, summary_rows
from spalp.experiments.runs import RunSpec, execute_run, is_complete
from spalp.experiments.sweep import run_sweep
from spalp.experiments.table1 import PAPER_TABLE1, TOY_CONFIGS, table1_markdown, table1_specs


def _spec(teacher="alp-gmm", seed=0, episodes=1200, **options):
    return RunSpec(
        kind="toy",
        env={"dims": 2, "cubes_per_dim": 10},
        teacher={"name": teacher, "options": options},
        seed=seed,
        episodes=episodes,
        labels={"env": "d2", "teacher": teacher},
    )


def test_run_directory_layout(tmp_path):
    spec = _spec("spalp", reward_bound=-0.4, fit_rate=100)
    summary = execute_run(spec, tmp_path / "run")
    run = tmp_path / "run"
    for name in ("config.json", "curve.csv", "fits.csv", "mixtures.npz", "teacher_state.npz"):
        assert (run / name).is_file(), name
    assert summary["episodes"] == 1200 and summary["seed"] == 0
    assert 0.0 <= summary["final_mastered"] <= 100.0 and summary["wall_seconds"] > 0
    assert RunSpec.from_dict(json.loads((run / "config.json").read_text())) == spec
    curve = np.loadtxt(run / "curve.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(curve[:, 0], [0, 1000, 1200])
    assert curve[-1, 1] == summary["final_mastered"]
    header = (run / "fits.csv").read_text().splitlines()[0].split(",")
    assert header == [
        "episode", "k", "mean_alp", "criterion", "alpha", "regularized", "mean_reward",
        "reward_bound",
    ]  # fmt: skip
    with np.load(run / "mixtures.npz", allow_pickle=False) as mix:
        np.testing.assert_array_equal(mix["fit_episodes"], np.arange(100, 1201, 100))
        k = mix["fit0_weights"].shape[0]
        assert mix["fit0_means"].shape == (k, 3) and mix["fit0_covariances"].shape == (k, 3, 3)
        assert mix["fit0_X"].shape == (100, 3)


def test_same_seed_same_summary(tmp_path):
    a = execute_run(_spec(), tmp_path / "a")
    b = execute_run(_spec(), tmp_path / "b")
    assert a["final_mastered"] == b["final_mastered"]
    assert (tmp_path / "a/fits.csv").read_text() == (tmp_path / "b/fits.csv").read_text()


def test_complete_run_is_never_redone(tmp_path):
    execute_run(_spec(), tmp_path / "run")
    before = (tmp_path / "run/summary.json").stat().st_mtime_ns
    execute_run(_spec(), tmp_path / "run")
    assert (tmp_path / "run/summary.json").stat().st_mtime_ns == before


def test_failed_run_records_traceback_and_leaves_no_summary(tmp_path):
    spec = _spec(teacher="alp-gmm", fit_rate=0)  # invalid option: fails inside the run
    with pytest.raises(ValueError, match="fit_rate"):
        execute_run(spec, tmp_path / "run")
    assert not is_complete(tmp_path / "run")
    failed = json.loads((tmp_path / "run/failed.json").read_text())
    assert "fit_rate" in failed["error"] and "Traceback" in failed["traceback"]


def test_half_finished_sweep_reruns_only_missing(tmp_path):
    specs = [_spec("random", seed=s, episodes=500) for s in range(4)]
    first = run_sweep(specs[:2], tmp_path, jobs=1, progress=False)
    assert first.skipped == 0 and len(first.summaries) == 2
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("summary.json")}
    second = run_sweep(specs, tmp_path, jobs=2, progress=False)
    assert second.skipped == 2 and len(second.summaries) == 4 and second.ok
    for p, t in stamps.items():
        assert p.stat().st_mtime_ns == t
    listing = json.loads((tmp_path / "sweep.json").read_text())["runs"]
    assert len(listing) == 4


def test_sweep_reports_failures_and_goes_on(tmp_path):
    specs = [_spec("random", seed=0, episodes=200), _spec("alp-gmm", seed=0, fit_rate=-1)]
    result = run_sweep(specs, tmp_path, jobs=1, progress=False)
    assert len(result.summaries) == 1 and len(result.failures) == 1
    assert "fit_rate" in result.failures[0][1]


def test_duplicate_runs_rejected(tmp_path):
    with pytest.raises(ValueError, match="same labels"):
        run_sweep([_spec(), _spec()], tmp_path, progress=False)


def test_aggregate_mean_standard_error_and_interval():
    summaries = [{"labels": {"env": "e", "teacher": "t"}, "kind": "toy", "final_mastered": v}
                 for v in (10.0, 20.0, 30.0)]  # fmt: skip
    (row,) = aggregate_rows(summary_rows(summaries), metrics=["final_mastered"])
    keys = (row["kind"], row["env"], row["teacher"], row["n"], row["failed"])
    assert keys == ("toy", "e", "t", 3, 0)
    assert row["final_mastered_mean"] == 20.0
    assert row["final_mastered_se"] == pytest.approx(10 / 3**0.5)
    half = 4.302652729911275 * 10 / 3**0.5  # t(0.975, 2 dof) * SE
    assert row["final_mastered_ci95_low"] == pytest.approx(20.0 - half)
    assert row["final_mastered_ci95_high"] == pytest.approx(20.0 + half)


def test_toy_cli_end_to_end(tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main(
        ["toy", "--teacher", "random", "spalp", "--reward-bound", "-0.3", "-0.6", "--episodes",
         "600", "--seeds", "0", "1", "--out", str(out), "--jobs", "2", "--quiet"]
    )  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert "spalp(rb=-0.3)" in printed and "spalp(rb=-0.6)" in printed and "random" in printed
    assert len(list(out.rglob("summary.json"))) == 6
    assert (out / "table.md").is_file()
    # Rerun: nothing to do.
    assert (
        main(
            [
                "toy",
                "--teacher",
                "random",
                "spalp",
                "--reward-bound",
                "-0.3",
                "-0.6",
                "--episodes",
                "600",
                "--seeds",
                "0",
                "1",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    assert "6 already done" in capsys.readouterr().out


def test_toy_cli_config_file_and_override(tmp_path, capsys):
    cfg = tmp_path / "toy.toml"
    cfg.write_text(
        'teacher = "random"\nepisodes = 300\nseeds = [3]\ndims = 3\n'
        f'out = "{tmp_path / "x"}"\n[env_options]\nthreshold = 50\n'
    )
    assert main(["toy", "--config", str(cfg), "--episodes", "400", "--quiet"]) == 0
    summary = json.loads(next((tmp_path / "x").rglob("summary.json")).read_text())
    assert summary["episodes"] == 400 and summary["seed"] == 3
    config = json.loads(next((tmp_path / "x").rglob("config.json")).read_text())
    assert config["env"]["cubes_per_dim"] == 5 and config["env"]["threshold"] == 50


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--teacher", "random", "--episodes", "0"], "episodes"),
        (["--teacher", "spalp", "--reward-bound", "0.5"], "reward_bound"),
        (["--teacher", "random", "--dims", "0"], "dims"),
    ],
)
def test_toy_cli_bad_input(tmp_path, capsys, args, message):
    assert main(["toy", *args, "--out", str(tmp_path), "--quiet"]) == 2
    assert message in capsys.readouterr().err


def test_bad_config_key(tmp_path):
    with pytest.raises(ValueError, match="unknown key"):
        merge_toy_config({"episodez": 3}, {})


def test_toy_specs_grid():
    cfg = merge_toy_config({}, {"teacher": ["alp-gmm", "spalp"], "reward_bound": [-0.1, -0.2]})
    specs = toy_specs(cfg)
    labels = sorted({s.labels["teacher"] for s in specs})
    assert labels == ["alp-gmm", "spalp(rb=-0.1)", "spalp(rb=-0.2)"]
    assert len(specs) == 9  # 3 teachers x 3 default seeds


def test_table1_grid_has_264_runs():
    specs = table1_specs()
    assert len(specs) == 264
    assert len({s.relpath for s in specs}) == 264


def test_table1_markdown_reports_every_row():
    summaries = []
    for d, _n, growth, tl in TOY_CONFIGS:
        env = f"d{d}-{growth}-{'tl' if tl else 'notl'}"
        for teacher, base in (("random", 10), ("alp-gmm", 40), ("spalp(rb=-0.4)", 45),
                              ("spalp(rb=-0.2)", 50)):  # fmt: skip
            for seed in range(3):
                summaries.append({"labels": {"env": env, "teacher": teacher}, "seed": seed,
                                  "episodes": 100, "final_mastered": base + seed})  # fmt: skip
    md = table1_markdown(summaries)
    assert md.count("spalp (best r_b) | -0.2") == 8
    assert md.count("spalp (fixed r_b) | -0.4") == 8
    assert "t = " in md and "p = " in md
    assert f"{PAPER_TABLE1[(2, 'linear', False)]['alp-gmm'][0]:.2f}" in md


def test_killed_sweep_resumes(tmp_path):
    """SIGKILL a sweep part-way: finished runs stay, unfinished ones have no summary, rerun ends."""
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "spalp.cli", "toy", "--teacher", "alp-gmm", "--episodes", "3000",
           "--seeds", "0", "1", "2", "3", "--out", str(out), "--jobs", "1", "--quiet"]  # fmt: skip
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, env=env, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and not _summaries(out):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = {p: p.stat().st_mtime_ns for p in out.rglob("summary.json")}
    assert 1 <= len(done) < 4
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    assert f"{len(done)} already done" in res.stdout
    assert len(list(out.rglob("summary.json"))) == 4
    for p, t in done.items():
        assert p.stat().st_mtime_ns == t
    # The resumed runs equal uninterrupted ones.
    fresh = execute_run(
        RunSpec.from_dict(json.loads(next(iter(done)).with_name("config.json").read_text())),
        tmp_path / "fresh",
    )
    assert json.loads(next(iter(done)).read_text())["final_mastered"] == fresh["final_mastered"]


@pytest.mark.slow
def test_alp_gmm_beats_random_on_2d_linear_face():
    """Reduced-size statistical check: ALP-GMM masters more cubes than random (d=2, linear)."""
    from scipy.stats import ttest_ind

    results = {}
    for teacher in ("random", "alp-gmm"):
        results[teacher] = [_run_inline(teacher, s, 8000) for s in range(3)]
    assert min(results["alp-gmm"]) > max(results["random"])
    assert ttest_ind(results["alp-gmm"], results["random"], equal_var=False).pvalue < 0.05


def _summaries(out: Path) -> list[str]:
    """summary.json files below ``out``; tolerant of directories vanishing during the scan."""
    return [
        os.path.join(d, "summary.json") for d, _, files in os.walk(out) if "summary.json" in files
    ]


def _run_inline(teacher: str, seed: int, episodes: int) -> float:
    from spalp.envs import HypercubeEnv
    from spalp.teachers import make

    env = HypercubeEnv(2, 10, unlock="face")
    t = make(teacher, env.task_space, seed=seed)
    for _ in range(episodes):
        task = t.sample()
        t.update(task, env.episode(task))
    return env.score()
