"""Tests for spalp.experiments.plots on small fake run and sweep directories."""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from _helpers import assert_png, write_csv
from spalp import TaskSpace
from spalp.experiments import plots
from spalp.teachers import make


def _write_run(
    run_dir: Path,
    *,
    env_label: str = "d2-linear-notl",
    teacher: str = "random",
    teacher_label: str | None = None,
    seed: int = 0,
    episodes: int = 3000,
    curve_kind: str = "curve",
) -> Path:
    """A run directory with the runner's layout; real teachers on a synthetic reward.

    The reward grows with the number of episodes spent near the origin corner, so a SPALP run
    starts squashed (low mean reward) and switches the squashing off later.
    """
    run_dir.mkdir(parents=True)
    rng = np.random.default_rng(seed)
    low, high = np.array([0.0, 0.0]), np.array([3.0, 6.0])
    space = TaskSpace(low, high)
    options: dict[str, object] = {}
    if teacher == "spalp":
        options = {"reward_bound": -0.4}
    if teacher != "random":
        options.update(fit_rate=250, k_range=(1, 3))
    if teacher != "random":
        options["reward_range"] = (0.0, 1.0)
    t = make(teacher, space, seed=seed, **options)
    visits = 0
    curve_rows, fit_rows = [], []
    arrays: dict[str, np.ndarray] = {}
    n_fits = 0
    for ep in range(1, episodes + 1):
        task = t.sample()
        u = (task - low) / (high - low)
        near = float(np.sum(u**2)) < 0.5
        visits += near
        reward = min(1.0, visits / 800) * (1.0 - 0.25 * float(np.sum(u**2)))
        t.update(task, float(np.clip(reward + 0.02 * rng.standard_normal(), 0.0, 1.0)))
        fits = getattr(t, "fits_", [])
        if len(fits) > n_fits:
            rec = fits[-1]
            row = [rec["episode"], rec["k"], rec["mean_alp"], rec["criterion"]]
            if teacher == "spalp":
                row += [rec["alpha"], int(rec["regularized"]), rec["mean_reward"]]
            fit_rows.append(row)
            w = slice(max(0, t.history_.n - t.fit_rate), t.history_.n)
            arrays[f"fit{n_fits}_weights"] = t.gmm_.weights
            arrays[f"fit{n_fits}_means"] = t.gmm_.means
            arrays[f"fit{n_fits}_covariances"] = t.gmm_.covariances
            arrays[f"fit{n_fits}_X"] = np.column_stack(
                [t.history_.tasks[w], t.window_alps()]
            ).astype(np.float32)
            n_fits += 1
        if ep % 500 == 0:
            curve_rows.append([ep, 100.0 * min(1.0, visits / 2000) * (0.8 + 0.1 * seed)])
    labels = {"env": env_label, "teacher": teacher_label or teacher}
    config = {
        "kind": "toy",
        "env": {"dims": 2},
        "teacher": {"name": teacher, "options": options},
        "seed": seed,
        "episodes": episodes,
        "labels": labels,
        "task_names": ["spacing (m)", "height (m)"],
    }
    (run_dir / "config.json").write_text(json.dumps(config))
    if curve_kind == "curve":
        write_csv(run_dir / "curve.csv", ["episode", "mastered"], curve_rows)
    else:
        write_csv(run_dir / "eval.csv", ["step", "mastered", "return"],
                   [[100 * e, m, 0.0] for e, m in curve_rows])
    if teacher != "random":
        header = ["episode", "k", "mean_alp", "criterion"]
        if teacher == "spalp":
            header += ["alpha", "regularized", "mean_reward"]
        write_csv(run_dir / "fits.csv", header, fit_rows)
        arrays["fit_episodes"] = np.array([r[0] for r in fit_rows])
        arrays["task_low"], arrays["task_high"] = low, high
        np.savez_compressed(run_dir / "mixtures.npz", **arrays)
    summary = {"final_mastered": curve_rows[-1][1], "episodes": episodes, "seed": seed,
               "wall_seconds": 0.1}
    (run_dir / "summary.json").write_text(json.dumps(summary))
    return run_dir


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sweep")
    (root / "sweep.json").write_text(json.dumps({"name": "test"}))
    for env in ("d2-linear-notl", "d2-sigmoid-tl"):
        for teacher, label in (("random", "random"), ("spalp", "spalp(rb=-0.4)")):
            for seed in (0, 1):
                _write_run(root / "runs" / env / label / f"seed{seed}", env_label=env,
                           teacher=teacher, teacher_label=label, seed=seed,
                           episodes=1500 if env == "d2-sigmoid-tl" else 3000)
    return root


@pytest.fixture(scope="module")
def spalp_run(sweep: Path) -> Path:
    return sweep / "runs" / "d2-linear-notl" / "spalp(rb=-0.4)" / "seed0"


def test_fixture_spalp_run_switches_squashing(spalp_run: Path) -> None:
    # The fixture must exercise both states for the alpha figure's shading to be tested.
    with (spalp_run / "fits.csv").open() as f:
        regs = {row["regularized"] for row in csv.DictReader(f)}
    assert regs == {"0", "1"}


def test_plot_curves_sweep(sweep: Path, tmp_path: Path) -> None:
    runs = plots.find_runs(sweep)
    assert len(runs) == 8
    assert_png(plots.plot_curves(runs, tmp_path / "curves.png"))


def test_plot_curves_eval_csv_and_single_seed(tmp_path: Path) -> None:
    run = _write_run(tmp_path / "rl", teacher="random", episodes=1000, curve_kind="eval")
    loaded = plots.load_run(run)
    assert loaded.x_name == "environment steps" and loaded.x[0] == 50000
    assert_png(plots.plot_curves([loaded], tmp_path / "c.png"))


def test_mean_se_uneven_seeds() -> None:
    xs, mean, se, n = plots._mean_se(
        [(np.array([1.0, 2.0, 3.0]), np.array([0.0, 2.0, 4.0])),
         (np.array([1.0, 2.0]), np.array([2.0, 4.0]))]
    )
    np.testing.assert_allclose(xs, [1, 2, 3])
    np.testing.assert_allclose(mean, [1, 3, 4])
    np.testing.assert_allclose(se, [1, 1, 0])
    np.testing.assert_array_equal(n, [2, 2, 1])


def test_plot_alpha(spalp_run: Path, tmp_path: Path) -> None:
    assert_png(plots.plot_alpha(spalp_run, tmp_path / "alpha.png"))


def test_plot_alpha_hand_made_off_periods(tmp_path: Path) -> None:
    run = _write_run(tmp_path / "r", teacher="random", episodes=500)
    rows = []
    for i in range(12):
        on = i % 4 in (0, 1)
        alpha = 0.3 * (i + 1) if on else math.inf
        rows.append([250 * (i + 1), 2, 0.1, -5.0, alpha, int(on), -0.5 if on else -0.3])
    write_csv(run / "fits.csv",
               ["episode", "k", "mean_alp", "criterion", "alpha", "regularized", "mean_reward"],
               rows)
    assert_png(plots.plot_alpha(run, tmp_path / "alpha.png"))
    ep = np.array([r[0] for r in rows], dtype=float)
    off = np.array([not r[5] for r in rows])
    assert plots._off_spans(ep, off, 3250.0) == [(750.0, 1250.0), (1750.0, 2250.0),
                                                  (2750.0, 3250.0)]


def test_plot_alpha_never_on(tmp_path: Path) -> None:
    run = _write_run(tmp_path / "r", teacher="random", episodes=500)
    write_csv(run / "fits.csv",
               ["episode", "k", "mean_alp", "criterion", "alpha", "regularized", "mean_reward"],
               [[250, 2, 0.1, -5.0, "inf", 0, -0.1], [500, 2, 0.1, -5.0, "inf", 0, -0.1]])
    assert_png(plots.plot_alpha(run, tmp_path / "alpha.png"))


def test_plot_alpha_rejects_non_spalp(sweep: Path, tmp_path: Path) -> None:
    random_run = sweep / "runs" / "d2-linear-notl" / "random" / "seed0"
    with pytest.raises(ValueError, match=r"no fits\.csv"):
        plots.plot_alpha(random_run, tmp_path / "a.png")
    alp = _write_run(tmp_path / "alp", teacher="alp-gmm", episodes=600)
    with pytest.raises(ValueError, match="SPALP"):
        plots.plot_alpha(alp, tmp_path / "a.png")


def test_plot_mixtures(spalp_run: Path, tmp_path: Path) -> None:
    assert_png(plots.plot_mixtures(spalp_run, tmp_path / "m.png"))
    assert_png(plots.plot_mixtures(spalp_run, tmp_path / "m2.png", episodes=(250, 3000, 6000)))


def test_nearest_fits() -> None:
    eps = np.array([250.0, 500.0, 750.0, 1000.0])
    assert plots._nearest_fits(eps, None) == [0, 1, 3]
    assert plots._nearest_fits(eps, (250, 3000, 6000)) == [0, 3]
    with pytest.raises(ValueError, match="episodes"):
        plots._nearest_fits(eps, [])


def test_ellipse_params() -> None:
    w, h, ang = plots._ellipse_params(np.array([[4.0, 0.0], [0.0, 1.0]]), 2.0)
    assert (w, h) == pytest.approx((8.0, 4.0))
    assert abs(math.sin(math.radians(ang))) == pytest.approx(0.0, abs=1e-12)


def _write_fake_mixture_run(run_dir: Path, d: int) -> Path:
    run_dir.mkdir(parents=True)
    rng = np.random.default_rng(0)
    (run_dir / "config.json").write_text(json.dumps({"seed": 0, "labels": {"env": "e",
                                                                           "teacher": "t"}}))
    (run_dir / "summary.json").write_text(json.dumps({"episodes": 500, "seed": 0}))
    arrays = {"fit_episodes": np.array([250.0, 500.0]), "task_low": np.zeros(d),
              "task_high": np.full(d, 2.0)}
    for i in range(2):
        arrays[f"fit{i}_weights"] = np.array([0.5, 0.5])
        arrays[f"fit{i}_means"] = rng.random((2, d + 1))
        arrays[f"fit{i}_covariances"] = np.stack([0.01 * np.eye(d + 1)] * 2)
        arrays[f"fit{i}_X"] = rng.random((50, d + 1)).astype(np.float32)
    np.savez(run_dir / "mixtures.npz", **arrays)
    return run_dir


def test_plot_mixtures_d3_projects_and_d1_errors(tmp_path: Path) -> None:
    assert_png(plots.plot_mixtures(_write_fake_mixture_run(tmp_path / "d3", 3),
                                    tmp_path / "m3.png"))
    with pytest.raises(ValueError, match="dimension >= 2"):
        plots.plot_mixtures(_write_fake_mixture_run(tmp_path / "d1", 1), tmp_path / "m1.png")


def test_plot_mixtures_rejects_random(sweep: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"no mixtures\.npz"):
        plots.plot_mixtures(sweep / "runs" / "d2-linear-notl" / "random" / "seed0",
                            tmp_path / "m.png")


def test_plot_squash(tmp_path: Path) -> None:
    assert_png(plots.plot_squash(tmp_path / "s.png"))
    assert_png(plots.plot_squash_alp(tmp_path / "sa.png", alpha=0.5))
    with pytest.raises(ValueError, match="alphas"):
        plots.plot_squash(tmp_path / "s.png", alphas=(0.5, -1))
    with pytest.raises(ValueError, match="alpha"):
        plots.plot_squash_alp(tmp_path / "s.png", alpha=0)
    with pytest.raises(ValueError, match=r"\.png"):
        plots.plot_squash(tmp_path / "s.pdf")


def test_plot_dir_sweep(sweep: Path, tmp_path: Path) -> None:
    out = tmp_path / "figs"
    paths = plots.plot_dir(sweep, out)
    names = sorted(p.name for p in paths)
    assert names == [
        "alpha_d2-linear-notl_spalp_rb=-0.4_seed0.png",
        "curves.png",
        "mixtures_d2-linear-notl_spalp_rb=-0.4_seed0.png",
        "squash.png",
        "squash_alp.png",
    ]
    for p in paths:
        assert p.parent == out
        assert_png(p)


def test_plot_dir_single_run_default_out(tmp_path: Path) -> None:
    run = _write_run(tmp_path / "run", teacher="alp-gmm", episodes=1000)
    paths = plots.plot_dir(run)
    assert {p.name for p in paths} == {"curves.png", "mixtures_d2-linear-notl_alp-gmm_seed0.png",
                                      "squash.png", "squash_alp.png"}
    assert all(p.parent == run / "figures" for p in paths)


def test_plot_dir_bad_paths(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        plots.plot_dir(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="neither a run directory"):
        plots.plot_dir(tmp_path / "empty")
    with pytest.raises(ValueError, match="not a run directory"):
        plots.load_run(tmp_path / "empty")


def test_cli(sweep: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser(prog="spalp")
    plots.add_plot_parser(parser.add_subparsers(dest="command"))
    (tmp_path / "empty").mkdir()
    args = parser.parse_args(["plot", str(tmp_path / "empty")])
    assert args.func(args) == 2
    assert "neither a run directory" in capsys.readouterr().err
    run = sweep / "runs" / "d2-sigmoid-tl" / "random" / "seed1"
    assert plots.main([str(run), "--out", str(tmp_path / "o")]) == 0
    printed = capsys.readouterr().out.split()
    assert len(printed) == 3 and all(Path(p).is_file() for p in printed)
