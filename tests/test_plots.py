"""Tests for :mod:`spalp.plots` on toy runs and sweeps written by the real toy runner."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

import spalp.experiments.toy  # noqa: F401 - registers the "toy" run kind
from _helpers import assert_png
from spalp import TaskSpace, plots
from spalp.experiments.runs import RunSpec, execute_run
from spalp.plots._mpl import panel_grid
from spalp.plots.curves import _legends, mean_se
from spalp.plots.fits import off_spans
from spalp.plots.mixtures import ellipse_params, nearest_snapshots
from spalp.records import FITS, FitLog, find_runs, read_mixtures, read_run, write_csv
from spalp.teachers import FitRecord, make

ENVS = {
    "d2-linear-notl": {"dims": 2},
    "d2-sigmoid-tl": {"dims": 2, "growth": "sigmoid", "transfer": True},
}
TEACHERS = {
    "random": ("random", {}),
    "spalp(rb=-0.4)": ("spalp", {"reward_bound": -0.4, "fit_rate": 100}),
}
SPALP_HEADER = ["episode", "k", "mean_alp", "criterion", "alpha", "regularized", "mean_reward"]


def _toy_run(
    root: Path,
    env: str,
    label: str,
    seed: int,
    episodes: int = 2000,
    env_options: dict | None = None,
    teacher: tuple | None = None,
) -> Path:
    """A toy run written by the runner (``execute_run``) under ``root``; its directory."""
    name, options = teacher or TEACHERS[label]
    spec = RunSpec(
        kind="toy",
        env=env_options or ENVS[env],
        teacher={"name": name, "options": options},
        seed=seed,
        episodes=episodes,
        labels={"env": env, "teacher": label},
    )
    execute_run(spec, root / spec.relpath)
    return root / spec.relpath


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sweep")
    for env in ENVS:
        for label in TEACHERS:
            for seed in (0, 1):
                _toy_run(root / "runs", env, label, seed, 3000 if env == "d2-linear-notl" else 2000)
    return root


@pytest.fixture(scope="module")
def spalp_run(sweep: Path) -> Path:
    return sweep / "runs" / "d2-linear-notl" / "spalp-rb-0.4" / "seed0"


@pytest.fixture(scope="module")
def alp_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("alp")
    return _toy_run(
        root, "d2-linear-notl", "alp-gmm", 0, 1500, teacher=("alp-gmm", {"fit_rate": 100})
    )


def test_fixture_spalp_run_switches_squashing(spalp_run: Path) -> None:
    # Both states must be present for the alpha figure's shading to be exercised.
    fits = read_run(spalp_run).fits()
    assert fits is not None and set(fits["regularized"]) == {0.0, 1.0}


def test_plot_curves_sweep_paths_and_records(sweep: Path, tmp_path: Path) -> None:
    runs = find_runs(sweep)
    assert len(runs) == 8
    assert_png(plots.plot_curves(runs, tmp_path / "curves.png"))
    assert_png(plots.plot_curves([read_run(p) for p in runs[:1]], tmp_path / "one.png"))


def test_plot_curves_without_rows(tmp_path: Path) -> None:
    run = _toy_run(tmp_path, "d2-linear-notl", "random", 0, 100)
    (run / "curve.csv").write_text("episode,mastered\n", encoding="utf-8")
    with pytest.raises(ValueError, match="no run has curve rows yet"):
        plots.plot_curves([run], tmp_path / "c.png")


def _panels(n: int, labels: list[list[str]]) -> tuple:
    fig, axes = panel_grid(n, (2.0, 2.0))
    for ax, names in zip(axes, labels, strict=True):
        for name in names:
            ax.plot([0, 1], [0, 1], label=name)
    _legends(fig, axes)
    return fig, axes


@pytest.mark.parametrize("n", [1, 2, 4])
def test_legends_one_per_panel_when_the_entries_differ(n: int) -> None:
    names = [[f"a{i}", "b"] for i in range(n)]
    fig, axes = _panels(n, names)
    assert [[t.get_text() for t in ax.get_legend().get_texts()] for ax in axes] == names
    assert not fig.legends and all(not ax.get_visible() for ax in fig.axes[n:])


def test_legends_shared_in_the_spare_slot_or_below() -> None:
    fig, axes = _panels(2 * 3 - 1, [["random (n=10)", "alp-gmm (n=10)"]] * 5)
    assert all(ax.get_legend() is None for ax in axes) and not fig.legends
    spare = fig.axes[5]
    assert spare.get_visible() and not spare.axison
    assert [t.get_text() for t in spare.get_legend().get_texts()] == ["random (n=10)",
                                                                      "alp-gmm (n=10)"]
    fig, axes = _panels(3, [["x", "y"]] * 3)  # a full grid: below the panels
    assert all(ax.get_legend() is None for ax in axes)
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["x", "y"]


def test_mean_se_uneven_seeds() -> None:
    xs, mean, se, n = mean_se(
        [
            (np.array([1.0, 2.0, 3.0]), np.array([0.0, 2.0, 4.0])),
            (np.array([1.0, 2.0]), np.array([2.0, 4.0])),
        ]
    )
    np.testing.assert_allclose(xs, [1, 2, 3])
    np.testing.assert_allclose(mean, [1, 3, 4])
    np.testing.assert_allclose(se, [1, 1, 0])  # sd 1.414 / sqrt(2); one seed: 0
    np.testing.assert_array_equal(n, [2, 2, 1])


def test_plot_alpha(spalp_run: Path, tmp_path: Path) -> None:
    assert_png(plots.plot_alpha(spalp_run, tmp_path / "alpha.png"))
    assert_png(plots.plot_alpha(read_run(spalp_run), tmp_path / "alpha2.png"))


def _with_fits(tmp_path: Path, rows: list[list[object]]) -> Path:
    """A SPALP toy run whose fits.csv is replaced by hand-made rows."""
    run = _toy_run(tmp_path, "d2-linear-notl", "spalp(rb=-0.4)", 0, 300)
    write_csv(run / FITS, SPALP_HEADER, rows)
    return run


def test_plot_alpha_hand_made_off_periods(tmp_path: Path) -> None:
    rows = []
    for i in range(12):
        on = i % 4 in (0, 1)
        rows.append(
            [
                250 * (i + 1),
                2,
                0.1,
                -5.0,
                0.3 * (i + 1) if on else math.inf,
                int(on),
                -0.5 if on else -0.3,
            ]
        )
    assert_png(plots.plot_alpha(_with_fits(tmp_path, rows), tmp_path / "alpha.png"))
    ep = np.array([r[0] for r in rows], dtype=float)
    off = np.array([not r[5] for r in rows])
    assert off_spans(ep, off, 3250.0) == [(750.0, 1250.0), (1750.0, 2250.0), (2750.0, 3250.0)]


def test_plot_alpha_never_on(tmp_path: Path) -> None:
    rows = [[100, 2, 0.1, -5.0, "inf", 0, -0.1], [200, 2, 0.1, -5.0, "inf", 0, -0.1]]
    assert_png(plots.plot_alpha(_with_fits(tmp_path, rows), tmp_path / "alpha.png"))


def test_plot_alpha_refuses_runs_without_spalp_fits(
    sweep: Path, alp_run: Path, tmp_path: Path
) -> None:
    random_run = sweep / "runs" / "d2-linear-notl" / "random" / "seed0"
    with pytest.raises(ValueError, match=r"no fit in fits\.csv \(the random teacher"):
        plots.plot_alpha(random_run, tmp_path / "a.png")
    with pytest.raises(ValueError, match="SPALP"):
        plots.plot_alpha(alp_run, tmp_path / "a.png")
    with pytest.raises(ValueError, match="still in its bootstrap"):
        plots.plot_alpha(_with_fits(tmp_path / "empty", []), tmp_path / "a.png")


def test_plot_mixtures(spalp_run: Path, alp_run: Path, tmp_path: Path) -> None:
    assert_png(plots.plot_mixtures(spalp_run, tmp_path / "m.png"))
    assert_png(plots.plot_mixtures(alp_run, tmp_path / "m2.png", episodes=(250, 3000, 6000)))


def test_nearest_snapshots(spalp_run: Path) -> None:
    mixtures = read_mixtures(spalp_run)
    assert mixtures.episodes.tolist() == list(range(100, 3001, 100))
    picked = nearest_snapshots(mixtures, None)
    assert [(s.episode, e) for s, e in picked] == [(100, None), (1500, None), (3000, None)]
    picked = nearest_snapshots(mixtures, (250, 3000, 6000))
    assert [(s.episode, e) for s, e in picked] == [(200, 250.0), (3000, None)]
    with pytest.raises(ValueError, match="episodes"):
        nearest_snapshots(mixtures, [])


def test_ellipse_params() -> None:
    w, h, ang = ellipse_params(np.array([[4.0, 0.0], [0.0, 1.0]]), 2.0)
    assert (w, h) == pytest.approx((8.0, 4.0))
    assert abs(math.sin(math.radians(ang))) == pytest.approx(0.0, abs=1e-12)


def _named_fit_log(run_dir: Path, space: TaskSpace, *, empty_fit: bool = False) -> Path:
    """A run whose fit log a real ALP-GMM teacher wrote (through FitLog) on ``space``."""
    run = _toy_run(run_dir, "e", "random", 0, 10, env_options={"dims": 1}, teacher=("random", {}))
    teacher = make("alp-gmm", space, fit_rate=60, k_range=(1, 3), seed=0)
    log = FitLog(run, space)
    teacher.add_fit_listener(log)
    rng = np.random.default_rng(0)
    for _ in range(180):
        task = teacher.sample()
        u = space.to_unit(task)
        teacher.update(task, float(np.clip(u[0] + 0.1 * rng.standard_normal(), 0, 1)))
    if empty_fit:  # a fit where no mixture was usable (k = 0)
        X = log.arrays[-1]["X"]
        log(
            FitRecord(
                episode=240,
                k=0,
                mean_alp=0.1,
                criterion=math.nan,
                tasks=X[:, :-1],
                alps=X[:, -1],
                log={**log.rows[-1], "episode": 240.0, "k": 0.0},
            )
        )
    log.flush()
    return run


@pytest.mark.parametrize("d", [1, 3])
def test_plot_mixtures_d1_and_d3_in_task_units(d: int, tmp_path: Path) -> None:
    names = ["phi", "r", "d"][:d]
    space = TaskSpace([0.4, 0.6, 0.75][:d], [1.6, 1.1, 4.0][:d], names=names)
    run = _named_fit_log(tmp_path / "run", space, empty_fit=True)
    assert read_mixtures(run).snapshots[-1].weights is None
    assert_png(plots.plot_mixtures(run, tmp_path / f"m{d}.png", episodes=(60, 180, 240)))
    if d == 3:
        assert_png(plots.plot_mixtures(run, tmp_path / "m3b.png", dims=(2, 0)))
        with pytest.raises(ValueError, match="dims"):
            plots.plot_mixtures(run, tmp_path / "bad.png", dims=(1, 1))


def test_plot_mixtures_d1_toy(tmp_path: Path) -> None:
    run = _toy_run(
        tmp_path,
        "d1",
        "alp-gmm",
        0,
        600,
        env_options={"dims": 1},
        teacher=("alp-gmm", {"fit_rate": 100}),
    )
    assert_png(plots.plot_mixtures(run, tmp_path / "m.png"))


def test_plot_mixtures_refuses_random(sweep: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"no fit in mixtures\.npz \(the random teacher"):
        plots.plot_mixtures(
            sweep / "runs" / "d2-linear-notl" / "random" / "seed0", tmp_path / "m.png"
        )


def test_figures_are_png_only(spalp_run: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\.png"):
        plots.plot_alpha(spalp_run, tmp_path / "a.pdf")


def test_plot_dir_sweep(sweep: Path, tmp_path: Path) -> None:
    out, msgs = tmp_path / "figs", []
    paths = plots.plot_dir(sweep, out, on_skip=msgs.append)
    assert sorted(p.name for p in paths) == [
        "alpha_d2-linear-notl_spalp_rb=-0.4_seed0.png",
        "curves.png",
        "mixtures_d2-linear-notl_spalp_rb=-0.4_seed0.png",
    ]
    for p in paths:
        assert p.parent == out
        assert_png(p)
    # The random teacher's run has no fit log: said, not silently left out.
    assert msgs == [
        "mixtures_d2-linear-notl_random_seed0.png skipped: d2-linear-notl | random | seed 0: "
        "no fit log (the random teacher publishes no ALP mixture fits)"
    ]


def test_plot_dir_single_run_default_out(alp_run: Path) -> None:
    paths = plots.plot_dir(alp_run, on_skip=pytest.fail)
    assert {p.name for p in paths} == {"curves.png", "mixtures.png"}
    assert all(p.parent == alp_run / "figures" for p in paths)


def test_plot_dir_reads_only_the_fit_log(spalp_run: Path, tmp_path: Path) -> None:
    """No teacher state is needed: the figures come from the records alone."""
    import shutil

    run = tmp_path / "copy"
    shutil.copytree(spalp_run, run)
    (run / "teacher_state.npz").unlink()
    names = {p.name for p in plots.plot_dir(run, tmp_path / "f", on_skip=pytest.fail)}
    assert names == {"curves.png", "mixtures.png", "alpha.png"}


def test_plot_dir_bad_paths(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        plots.plot_dir(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="neither a run directory"):
        plots.plot_dir(tmp_path / "empty")


def test_cli(sweep: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from spalp.cli import build_parser
    from spalp.plots.cli import main

    parser = argparse.ArgumentParser(prog="spalp")
    plots.add_plot_parser(parser.add_subparsers(dest="command"))
    (tmp_path / "empty").mkdir()
    args = parser.parse_args(["plot", str(tmp_path / "empty")])
    assert args.func(args) == 2
    assert "neither a run directory" in capsys.readouterr().err
    run = sweep / "runs" / "d2-sigmoid-tl" / "spalp-rb-0.4" / "seed1"
    assert main([str(run), "--out", str(tmp_path / "o")]) == 0
    printed = capsys.readouterr().out.split()
    assert sorted(Path(p).name for p in printed) == ["alpha.png", "curves.png", "mixtures.png"]
    args = build_parser().parse_args(["plot", str(run), "--out", str(tmp_path / "o2")])
    assert args.func(args) == 0
