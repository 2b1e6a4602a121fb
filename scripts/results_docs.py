"""The tables of docs/results, regenerated from the per-run data in docs/results/data/.

    python scripts/results_docs.py --check    # exit 1 if any table differs from its data
    python scripts/results_docs.py --write    # rewrite the tables from the data
    python scripts/results_docs.py --figures  # redraw the documents' figures from the data
    python scripts/results_docs.py --collect NAME SWEEP_DIR ...   # data/NAME.csv from sweeps
    python scripts/results_docs.py --collect-part NAME PART SWEEP_DIR ...  # one piece of it
    python scripts/results_docs.py --merge NAME    # data/NAME.csv from its committed pieces

A generated table sits in its document between two markers::

    <!-- results:NAME -->
    ...
    <!-- /results:NAME -->

and :data:`BLOCKS` says how ``NAME`` is made from the CSV files alone (never from run
directories, never by hand). ``--check`` (``make results-check``, run by ``make test``) fails on
any difference, naming the block; text outside the markers is prose, checked by reading.
"""

from __future__ import annotations

import argparse
import difflib
import re
import sys
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from spalp.experiments.data import read_data, summaries
from spalp.experiments.table1 import table1_markdown

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "results"
DATA = DOCS / "data"

#: The command that made the Table 1 runs (shown in the generated document).
TABLE1_COMMAND = "spalp reproduce table1 --n-seeds 3 --episodes 40000 --jobs 2 --out runs/table1"


def table1() -> str:
    """docs/results/table1.md, whole: our Table 1 beside the paper's."""
    rows = read_data(DATA / "table1.csv")
    return table1_markdown(summaries(rows), command=TABLE1_COMMAND)


#: The candidate rows of docs/results/harder_toy.md, in its order, with their descriptions.
HARDER_ROWS = {
    "d2c20": "d = 2, 20 cubes per dimension (`d2c20`)",
    "d3c8": "d = 3, 8 cubes per dimension (`d3c8`)",
    "d2c10t4": "d = 2, 10 cubes, 2 irrelevant dimensions (`d2c10t4`, `task_dims = 4`)",
    "d2c20t4": "d = 2, 20 cubes, 2 irrelevant dimensions (`d2c20t4`)",
}
HARDER_TEACHERS = ("random", "alp-gmm", "alp-gmm-fifo2000")


def _mean_se(values: list[float]) -> str:
    v = np.asarray(values, dtype=float)
    se = v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else float("nan")
    return f"{v.mean():.2f} ± {se:.2f}"


def harder_toy() -> str:
    """The calibration table of docs/results/harder_toy.md (final % mastered, mean ± SE)."""
    final: dict[tuple[str, str], list[float]] = {}
    for row in read_data(DATA / "harder_toy.csv"):
        final.setdefault((row["env"], row["teacher"]), []).append(row["final_mastered"])
    lines = ["| configuration | random | ALP-GMM | ALP-GMM, FIFO 2000 | verdict |",
             "|---|---:|---:|---:|---|"]  # fmt: skip
    for name, description in HARDER_ROWS.items():
        cells = [_mean_se(final[(name, t)]) for t in HARDER_TEACHERS]
        saturated = np.mean(final[(name, "alp-gmm-fifo2000")]) >= 100
        verdict = "saturates with the FIFO: drop" if saturated else "far from saturation: keep"
        lines.append(f"| {description} | {' | '.join(cells)} | {verdict} |")
    return "\n".join(lines)




def table1_figures() -> list[Path]:
    """docs/results/toy/curves.png: % mastered of every Table 1 configuration and teacher."""
    from spalp.experiments.data import read_curves, records
    from spalp.plots import plot_curves

    runs = records(read_data(DATA / "table1.csv"), read_curves(DATA / "table1_curves.csv"))
    return [plot_curves(runs, DOCS / "toy" / "curves.png")]


BASELINE_ROWS = [f"d{d}-{g}-{tl}" for d in (2, 3) for g in ("linear", "sigmoid")
                 for tl in ("notl", "tl")]  # fmt: skip


def _welch_p(a: np.ndarray, b: np.ndarray) -> float:
    """Welch's two-sided p of two samples (NaN when neither has variance)."""
    from scipy import stats

    if a.std() == 0 and b.std() == 0:
        return float("nan")
    with warnings.catch_warnings():  # one side constant: scipy's precision note, not an error
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def toy_baselines() -> str:
    """docs/results/toy_baselines.md's table: RIAC and Covar-GMM beside Table 1's random and
    ALP-GMM (the same seeds), Welch on the per-seed values, Holm over the rows with a p-value."""
    from spalp.experiments.stats import holm

    final: dict[tuple[str, str], list[float]] = {}
    for name in ("toy_baselines", "table1"):
        for row in read_data(DATA / f"{name}.csv"):
            final.setdefault((row["env"], row["teacher"]), []).append(row["final_mastered"])
    v = {k: np.asarray(x) for k, x in final.items()}
    cells = [(row, t) for row in BASELINE_ROWS for t in ("riac", "covar-gmm")]
    p = [_welch_p(v[c], v[(c[0], "alp-gmm")]) for c in cells]
    finite = [i for i, x in enumerate(p) if np.isfinite(x)]
    corrected = dict(zip(finite, holm([p[i] for i in finite]), strict=True))
    lines = ["| row | teacher | ours (mean ± SE) | random (Table 1) | ALP-GMM (Table 1) | "
             "vs ALP-GMM | Welch p | p (Holm) |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for i, (row, teacher) in enumerate(cells):
        ours, alp = v[(row, teacher)], v[(row, "alp-gmm")]
        pw = f"{p[i]:.3g} | {corrected[i]:.3g}" if i in corrected else "n/a (no variance) |"
        lines.append(
            f"| {row} | {teacher} | {_mean_se(list(ours))} (n={ours.size}) | "
            f"{_mean_se(list(v[(row, 'random')]))} | {_mean_se(list(alp))} | "
            f"{ours.mean() - alp.mean():+.2f} | {pw} |"
        )
    return "\n".join(lines)


def _curve_cells(name: str, metric: str, run: str, digits: int) -> str:
    from spalp.experiments.data import read_curves

    _, v = read_curves(DATA / f"{name}_curves.csv", metric)[("all", run)]
    return ", ".join(f"{value:.{digits}f}" for value in v)


def _steps(name: str, run: str, metric: str) -> str:
    from spalp.experiments.data import read_curves

    x, _ = read_curves(DATA / f"{name}_curves.csv", metric)[("all", run)]
    return f"{int(x[0]) // 1000}k … {int(x[-1]) // 1000}k"


#: The single-seed SAC runs of docs/results/README.md: teacher -> (label, run).
WALKER_RUNS = {"random": "random", "alp-gmm": "alp-gmm", "spalp (r_b = -0.1)": "spalp"}


def _sac_table(name: str, columns: tuple[tuple[str, str], ...], digits: int) -> str:
    """A single-seed SAC table: per teacher, each column's value at every evaluation."""
    steps = _steps(name, "random-s0", columns[0][0])
    header = " | ".join(f"{words} at {steps}" for _, words in columns)
    lines = [f"| teacher | {header} |", "|---|" + "---|" * len(columns)]
    for label, teacher in WALKER_RUNS.items():
        cells = [_curve_cells(name, metric, f"{teacher}-s0", digits) for metric, _ in columns]
        lines.append(f"| {label} | {' | '.join(cells)} |")
    return "\n".join(lines)


def walker() -> str:
    """Stump Tracks, SAC, one seed per teacher: % mastered and mean test return per evaluation."""
    return _sac_table("walker", (
        ("percent_mastered", "% of the 50 test tracks mastered (return > 230)"),
        ("mean_return", "mean test return")), 0)  # fmt: skip


def ball() -> str:
    """Ball catching, SAC, one seed per teacher: catch rates on both test sets per evaluation."""
    return _sac_table("ball", (("catch_rate_target", "target catch rate (%)"),
                               ("catch_rate_uniform", "uniform catch rate (%)")), 1)  # fmt: skip


#: The SB3-vs-JAX validation (#21 item 7): the margin of the equivalence test, discounted return.
EQUIVALENCE_MARGIN = 0.5
#: The validation's runs: SB3 PPO, and jax-ppo with the time limit bootstrapped as SB3 does and
#: as a terminal state (the reference's PPO2, jax-ppo's default).
STUDENTS = ("sb3-ppo", "jax-ppo-bootstrap", "jax-ppo")


def toy_zoo() -> str:
    """docs/results/toy_zoo.md's tables, as its plan fixes them (spalp.experiments.toy_zoo)."""
    from spalp.experiments.data import read_curves
    from spalp.experiments.toy_zoo import report

    return report(read_data(DATA / "toy_zoo.csv"), read_curves(DATA / "toy_zoo_curves.csv"))


def toy_zoo_ranks() -> str:
    """docs/results/toy_zoo.md's mean ranks with ties shared (descriptive, not in its plan)."""
    from spalp.experiments.data import read_curves
    from spalp.experiments.toy_zoo import mid_ranks

    return mid_ranks(read_data(DATA / "toy_zoo.csv"), read_curves(DATA / "toy_zoo_curves.csv"))


def toy_zoo_teachers() -> str:
    """docs/results/toy_zoo.md's final teacher metrics (descriptive, as its plan has them)."""
    from spalp.experiments.toy_zoo import teacher_metrics

    return teacher_metrics(read_data(DATA / "toy_zoo.csv"))


def toy_zoo_wall() -> str:
    """docs/results/toy_zoo.md's wall times per teacher (data/toy_zoo_wall.csv: this machine's
    measurement, not a result a rerun reproduces)."""
    from spalp.experiments.data import read_wall_times, wall_table
    from spalp.experiments.toy_zoo import TEACHERS

    table = wall_table(read_wall_times(DATA / "toy_zoo_wall.csv"), TEACHERS, (40_000, "episode"))
    return table + "(One core per run; two runs at a time.)\n"


def toy_zoo_figure() -> list[Path]:
    """docs/results/toy/zoo_curves.png: % mastered of every teacher on every row, from the data."""
    from spalp.experiments.data import read_curves, records
    from spalp.plots import plot_curves

    runs = records(read_data(DATA / "toy_zoo.csv"), read_curves(DATA / "toy_zoo_curves.csv"))
    return [plot_curves(runs, DOCS / "toy" / "zoo_curves.png")]


#: The command that made the runs of docs/results/beyond.md (its report names it).
BEYOND_COMMAND = "spalp reproduce beyond --out runs/beyond-harder --jobs 2"


def beyond() -> str:
    """docs/results/beyond.md's report, as ``spalp reproduce beyond`` writes it but for its title:
    the options chosen on the tuning runs, the held-out means, differences, intervals and tests,
    all recomputed from data/beyond.csv (the tuning and held-out runs)."""
    from spalp.experiments.beyond import PROTOCOL, choose, report

    rows = read_data(DATA / "beyond.csv")
    chosen = choose(PROTOCOL, summaries(rows, "tuning"))
    text = report(PROTOCOL, chosen, summaries(rows, "heldout"), BEYOND_COMMAND)
    return text.split("\n", 2)[2].lstrip("\n")


def beyond_figures() -> list[Path]:
    """docs/results/beyond/curves.png: % mastered of every held-out run group, from the data.
    (The ALP-scale and alpha figures beside it need the fits of the run directories: the command
    draws them, ``spalp.plots.plot_beyond``.)"""
    from spalp.experiments.data import read_curves, records
    from spalp.plots import plot_curves

    runs = records(read_data(DATA / "beyond.csv"), read_curves(DATA / "beyond_curves.csv"),
                   split="heldout")  # fmt: skip
    return [plot_curves(runs, DOCS / "beyond" / "curves.png")]


def point_mass_equivalence() -> str:
    """docs/results/point_mass.md's validation table: SB3 PPO and jax-ppo, random teacher, 10
    seeds each, 200 iterations; TOST of the final uniform discounted return within +-0.5."""
    from spalp.experiments.stats import equivalence

    rows = read_data(DATA / "point_mass_equivalence.csv")
    values = {s: {m: np.array([r[m] for r in rows if r["env"] == s]) for m in
                  ("final_uniform_return", "final_uniform_success", "final_target_return",
                   "mean_uniform_return")} for s in STUDENTS}  # fmt: skip
    lines = ["| student | n | final uniform return (mean ± SE) | mean uniform return over "
             "training | final uniform success % | final target return |",
             "|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for s in STUDENTS:
        v = values[s]
        lines.append(f"| {s} | {v['final_uniform_return'].size} | "
                     f"{_mean_se(list(v['final_uniform_return']))} | "
                     f"{_mean_se(list(v['mean_uniform_return']))} | "
                     f"{_mean_se(list(v['final_uniform_success']))} | "
                     f"{_mean_se(list(v['final_target_return']))} |")  # fmt: skip
    final = {s: values[s]["final_uniform_return"] for s in STUDENTS}
    lines.append("")
    for student in STUDENTS[1:]:
        eq = equivalence(final[student], final["sb3-ppo"], margin=EQUIVALENCE_MARGIN)
        verdict = "equivalent" if eq.p < 0.05 else "not shown equivalent"
        lines.append(f"- {student} - sb3-ppo, final uniform return: {eq.difference:+.3f}, 90 % "
                     f"Welch interval [{eq.low:.3f}, {eq.high:.3f}], TOST p = {eq.p:.3g} for a "
                     f"margin of ±{EQUIVALENCE_MARGIN}: **{verdict}** at 5 %.")  # fmt: skip
    return "\n".join(lines)


def point_mass_jax() -> str:
    """docs/results/point_mass.md's comparison: the tables of its plan, from the per-run data."""
    from spalp.experiments.point_mass_report import report

    return report(read_data(DATA / "point_mass_jax.csv"))


def point_mass_jax_rerun() -> str:
    """docs/results/point_mass.md's replication (the plan's addendum): the same tables, seeds
    1020-1039, the runner with its 64-task queue."""
    from spalp.experiments.point_mass_report import report

    return report(read_data(DATA / "point_mass_jax_rerun.csv"))


def point_mass_replication() -> str:
    """The plan's primary pairs in the first run set and in the replication, side by side."""
    from spalp.experiments.point_mass_report import replication

    return replication(read_data(DATA / "point_mass_jax.csv"),
                       read_data(DATA / "point_mass_jax_rerun.csv"))  # fmt: skip


def point_mass_zoo() -> str:
    """docs/results/point_mass.md's teacher zoo (the plan's addendum 2): every registered teacher
    on seeds 1020-1039, the zoo's primary pairs marked, Holm over the 28 pairs."""
    from spalp.experiments.point_mass_report import ZOO_PRIMARY, report

    return report(read_data(DATA / "point_mass_zoo.csv"), primary=ZOO_PRIMARY)


def point_mass_zoo_primary() -> str:
    """The zoo's primary pairs on the plan's primary metrics."""
    from spalp.experiments.point_mass_report import primary_table

    return primary_table(read_data(DATA / "point_mass_zoo.csv"))


def point_mass_zoo_same() -> str:
    """Which of the zoo's runs equal the replication's (the same teacher, seed and code)."""
    from spalp.experiments.point_mass_report import same_runs

    return same_runs(read_data(DATA / "point_mass_jax_rerun.csv"),
                     read_data(DATA / "point_mass_zoo.csv"))  # fmt: skip


def point_mass_sb3() -> str:
    """docs/results/point_mass.md's SB3 cross-check (6 teachers x 5 seeds, half the budget): every
    pair on every metric, Holm over the 15 pairs; no pair was named in advance."""
    from spalp.experiments.point_mass_report import report

    return report(read_data(DATA / "point_mass_sb3.csv"), primary=())


def point_mass_sb3_runs() -> str:
    """The SB3 cross-check's 30 runs, one line each (the solving runs, SPDL's final
    distributions)."""
    from spalp.experiments.data import read_curves
    from spalp.experiments.point_mass_report import run_table

    curves = read_curves(DATA / "point_mass_sb3_curves.csv", "target_success")
    return "\n".join(run_table(read_data(DATA / "point_mass_sb3.csv"), curves)) + "\n"


def point_mass_sb3_wall() -> str:
    """The SB3 cross-check's wall times per teacher (data/point_mass_sb3_wall.csv)."""
    from spalp.experiments.data import read_wall_times, wall_table

    rows = read_wall_times(DATA / "point_mass_sb3_wall.csv")
    return wall_table(rows)


def _ten_teachers() -> list[dict]:
    """The zoo's eight teachers and addendum 3's two neural ones, the same seeds 1020-1039."""
    return read_data(DATA / "point_mass_zoo.csv") + read_data(DATA / "point_mass_neural.csv")


def point_mass_neural() -> str:
    """The ten teachers of the plan's addendum 3: every pair, Holm over the 45 pairs, the zoo's
    and the neural set's primary pairs marked."""
    from spalp.experiments.point_mass_report import NEURAL_PRIMARY, ZOO_PRIMARY, report

    return report(_ten_teachers(), primary=ZOO_PRIMARY + NEURAL_PRIMARY)


def point_mass_neural_primary() -> str:
    """Addendum 3's primary pairs on the plan's primary metrics, Holm over the 45 pairs."""
    from spalp.experiments.point_mass_report import NEURAL_PRIMARY, primary_table

    return primary_table(_ten_teachers(), primary=NEURAL_PRIMARY)


def point_mass_equivalence_figure() -> list[Path]:
    """docs/results/point_mass/validation.png: the uniform and target returns of the three
    validation students over env steps, mean ± SE over their 10 seeds."""
    from spalp.experiments.data import read_curves
    from spalp.plots._mpl import colours, pyplot, save

    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    panels = (("uniform_return", "uniform: mean discounted return"),
              ("target_return", "target: mean discounted return"))  # fmt: skip
    for ax, (metric, title) in zip(axes, panels, strict=True):
        curves = read_curves(DATA / "point_mass_equivalence_curves.csv", metric)
        for colour, student in zip(colours(len(STUDENTS)), STUDENTS, strict=True):
            runs = [v for (_, run), v in curves.items() if run.split("/")[0] == student]
            x, y = runs[0][0], np.stack([v for _, v in runs])
            se = y.std(axis=0, ddof=1) / np.sqrt(len(runs))
            ax.plot(x / 1000, y.mean(axis=0), color=colour, label=f"{student} ({len(runs)})")
            ax.fill_between(x / 1000, y.mean(axis=0) - se, y.mean(axis=0) + se, color=colour,
                            alpha=0.2)  # fmt: skip
        ax.set_title(title)
        ax.set_xlabel("env steps (thousands)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return [save(fig, DOCS / "point_mass" / "validation.png")]


#: The panels of a point-mass teacher figure: (metric of the curves file, title).
POINT_MASS_PANELS = (("target_return", "target: mean discounted return"),
                     ("target_success", "target: success rate (%)"),
                     ("uniform_return", "uniform: mean discounted return"))  # fmt: skip


def point_mass_teacher_figure(data: str | tuple[str, ...], png: str) -> list[Path]:
    """docs/results/point_mass/<png>: the target return, target success and uniform return of
    every teacher of ``data/<data>.csv`` (one name or several, their runs together) over env
    steps, mean ± SE over its seeds (one colour and name per teacher, the same in every figure)."""
    from spalp.experiments.data import read_curves
    from spalp.plots._mpl import pyplot, save
    from spalp.plots._style import teacher_styles

    names = (data,) if isinstance(data, str) else data
    teacher_of = {r["run"]: r["teacher_name"] for n in names for r in read_data(DATA / f"{n}.csv")}
    styles = teacher_styles(sorted(set(teacher_of.values())))
    plt = pyplot()
    fig, axes = plt.subplots(1, len(POINT_MASS_PANELS), figsize=(16, 4))
    for ax, (metric, title) in zip(axes, POINT_MASS_PANELS, strict=True):
        curves = {k: v for n in names for k, v in read_curves(DATA / f"{n}_curves.csv",
                                                              metric).items()}  # fmt: skip
        for teacher, style in styles.items():
            runs = [v for (_, run), v in curves.items() if teacher_of[run] == teacher]
            x, y = runs[0][0], np.stack([v for _, v in runs])
            mean, se = y.mean(axis=0), y.std(axis=0, ddof=1) / np.sqrt(len(runs))
            ax.plot(x / 1000, mean, color=style.colour, label=f"{style.name} ({len(runs)})")
            ax.fill_between(x / 1000, mean - se, mean + se, color=style.colour, alpha=0.2)
        ax.set_title(title)
        ax.set_xlabel("env steps (thousands)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return [save(fig, DOCS / "point_mass" / png)]


def collect_point_mass(name: str, labelled: list[str]) -> list[Path]:
    """``data/<name>.csv`` from ``LABEL=DIR`` pairs of point-mass run folders (``DIR/runs``);
    each run's ``env`` column is its folder's label (the student); and the runs' wall times,
    ``data/<name>_wall.csv``."""
    from spalp.experiments.data import write_data, write_wall_times
    from spalp.experiments.point_mass_report import collect as collect_runs

    runs, curves, folders = [], [], []
    for item in labelled:
        label, sep, folder = item.partition("=")
        if not sep or not label:
            raise SystemExit(f"--collect-point-mass: expected LABEL=DIR, got {item!r}")
        folders.append(Path(folder))
        more, points = collect_runs(folders[-1])
        for row in more:
            row["env"], row["run"] = label, f"{label}/{row['run']}"
        for point in points:
            point["run"] = f"{label}/{point['run']}"
        runs += more
        curves += points
    return [*write_data(DATA, name, runs, curves), write_wall_times(DATA, name, folders)]


#: The figures the documents show, drawn from the same data by ``--figures`` (``make results``);
#: not checked byte for byte (matplotlib's output varies with its version and fonts).
FIGURES: dict[str, Callable[[], list[Path]]] = {
    "table1": table1_figures,
    "beyond": beyond_figures,
    "toy_zoo": toy_zoo_figure,
    "point_mass_equivalence": point_mass_equivalence_figure,
    "point_mass_jax": lambda: point_mass_teacher_figure("point_mass_jax", "jax_curves.png"),
    "point_mass_jax_rerun": lambda: point_mass_teacher_figure("point_mass_jax_rerun",
                                                              "jax_rerun_curves.png"),
    "point_mass_zoo": lambda: point_mass_teacher_figure("point_mass_zoo", "zoo_curves.png"),
    "point_mass_sb3": lambda: point_mass_teacher_figure("point_mass_sb3", "curves.png"),
    "point_mass_neural": lambda: point_mass_teacher_figure(("point_mass_zoo", "point_mass_neural"),
                                                           "ten_curves.png"),
}


#: block name -> (document, function making the block's text from the data).
BLOCKS: dict[str, tuple[str, Callable[[], str]]] = {
    "table1": ("table1.md", table1),
    "harder_toy": ("harder_toy.md", harder_toy),
    "toy_baselines": ("toy_baselines.md", toy_baselines),
    "beyond": ("beyond.md", beyond),
    "toy_zoo": ("toy_zoo.md", toy_zoo),
    "toy_zoo_ranks": ("toy_zoo.md", toy_zoo_ranks),
    "toy_zoo_teachers": ("toy_zoo.md", toy_zoo_teachers),
    "toy_zoo_wall": ("toy_zoo.md", toy_zoo_wall),
    "walker": ("README.md", walker),
    "ball": ("README.md", ball),
    "point_mass_jax": ("point_mass.md", point_mass_jax),
    "point_mass_replication": ("point_mass.md", point_mass_replication),
    "point_mass_jax_rerun": ("point_mass.md", point_mass_jax_rerun),
    "point_mass_equivalence": ("point_mass.md", point_mass_equivalence),
    "point_mass_zoo_same": ("point_mass.md", point_mass_zoo_same),
    "point_mass_zoo_primary": ("point_mass.md", point_mass_zoo_primary),
    "point_mass_zoo": ("point_mass.md", point_mass_zoo),
    "point_mass_neural_primary": ("point_mass.md", point_mass_neural_primary),
    "point_mass_neural": ("point_mass.md", point_mass_neural),
    "point_mass_sb3": ("point_mass.md", point_mass_sb3),
    "point_mass_sb3_runs": ("point_mass.md", point_mass_sb3_runs),
    "point_mass_sb3_wall": ("point_mass.md", point_mass_sb3_wall),
}


#: Blocks (and figures) whose runs have not landed yet: block name -> the data file it needs.
#: While that file is absent *and* the document has no markers for the block, ``--check`` and
#: ``--figures`` report it as pending and skip it; markers without the data, or the data without
#: markers, are errors (a deleted data file cannot pass as pending).
AWAITING: dict[str, str] = {}


def pending(name: str, text: str | None = None) -> bool:
    """Whether block or figure ``name`` awaits its data (see :data:`AWAITING`); ``ValueError``
    when the data are absent but ``text`` (its document) already has the block's markers."""
    needed = AWAITING.get(name)
    if needed is None or (DATA / needed).exists():
        return False
    if text is not None and _block(name).search(text):
        raise ValueError(f"has its markers but its data file {_shown(DATA / needed)} is missing")
    return True


def _block(name: str) -> re.Pattern[str]:
    return re.compile(
        rf"(<!-- results:{re.escape(name)} -->\n)(.*?)(<!-- /results:{re.escape(name)} -->)",
        re.DOTALL,
    )


def regenerate(name: str, text: str) -> str:
    """``text`` (a document) with block ``name`` made anew; ``ValueError`` without its markers."""
    pattern = _block(name)
    if not pattern.search(text):
        raise ValueError(f"no <!-- results:{name} --> ... <!-- /results:{name} --> markers")
    body = BLOCKS[name][1]().rstrip("\n") + "\n"
    return pattern.sub(lambda m: m.group(1) + body + m.group(3), text, count=1)


def collect(name: str, sweeps: list[Path]) -> list[Path]:
    """``data/<name>.csv`` (and its curves), and the runs' wall times ``data/<name>_wall.csv``,
    from the finished runs of several sweep folders."""
    from spalp.experiments.data import write_sweep_data, write_wall_times

    written = write_sweep_data(DATA, name, [("all", sweep) for sweep in sweeps])
    return [*written, write_wall_times(DATA, name, sweeps)]


def parts_dir(name: str) -> Path:
    """Where the pieces of ``data/<name>.csv`` are kept: ``data/<name>_parts/``; ``ValueError``
    for a name that is not letters, digits, '-' or '_'."""
    from spalp.experiments.data import _check_name

    _check_name(name)
    return DATA / f"{name}_parts"


def collect_part(name: str, part: str, sweeps: list[Path]) -> list[Path]:
    """One piece of ``data/<name>.csv`` (``data/<name>_parts/<part>.csv``, its curves and wall
    times) from sweep folders: results committed as they come, for runs made over several
    sessions whose folders do not outlive them; :func:`merge` joins the pieces."""
    from spalp.experiments.data import write_sweep_data, write_wall_times

    folder = parts_dir(name)
    folder.mkdir(exist_ok=True)
    written = write_sweep_data(folder, part, [("all", sweep) for sweep in sweeps])
    return [*written, write_wall_times(folder, part, sweeps)]


def merge(name: str) -> list[Path]:
    """``data/<name>.csv``, its curves and wall times from every piece in ``data/<name>_parts/``
    (:func:`collect_part`): the files one ``--collect`` of all the sweep folders would write."""
    from spalp.experiments.data import merge_parts

    folder = parts_dir(name)
    parts = sorted(p.with_suffix("") for p in folder.glob("*.csv")
                   if not p.stem.endswith(("_curves", "_wall")))  # fmt: skip
    if not parts:
        raise ValueError(f"{_shown(folder)} holds no pieces (see --collect-part)")
    return merge_parts(DATA, name, parts)


def _shown(path: Path) -> Path:
    return path.relative_to(ROOT) if path.is_relative_to(ROOT) else path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--check", action="store_true", help="fail on any difference")
    mode.add_argument("--write", action="store_true", help="rewrite the blocks")
    mode.add_argument("--figures", action="store_true", help="redraw the figures from the data")
    mode.add_argument("--collect", nargs="+", metavar=("NAME", "SWEEP_DIR"),
                      help="write data/NAME.csv from the runs of these sweep folders")
    mode.add_argument("--collect-part", nargs="+", metavar=("NAME", "PART", "SWEEP_DIR"),
                      help="write data/NAME_parts/PART.csv from the runs of these sweep folders")
    mode.add_argument("--merge", metavar="NAME",
                      help="write data/NAME.csv from the pieces in data/NAME_parts/")
    mode.add_argument("--collect-point-mass", nargs="+", metavar=("NAME", "LABEL=DIR"),
                      help="write data/NAME.csv from point-mass run folders, each labelled")
    mode.add_argument("--collect-evaluations", nargs=3, metavar=("NAME", "KIND", "FOLDER"),
                      help="write data/NAME.csv from a folder of <teacher>-s<seed>.csv "
                      "evaluation files (runs kept as their evaluation.csv only)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.collect:
        if len(args.collect) < 2:
            parser.error("--collect needs a name and at least one sweep folder")
        for path in collect(args.collect[0], [Path(d) for d in args.collect[1:]]):
            print(f"wrote {_shown(path)}")
        return 0
    if args.collect_part or args.merge:
        if args.collect_part and len(args.collect_part) < 3:
            parser.error("--collect-part needs a name, a part and at least one sweep folder")
        try:
            if args.merge:
                written = merge(args.merge)
            else:
                name, part, *folders = args.collect_part
                written = collect_part(name, part, [Path(d) for d in folders])
        except (OSError, ValueError) as exc:
            print(f"results_docs: {exc}", file=sys.stderr)
            return 2
        for path in written:
            print(f"wrote {_shown(path)}")
        return 0
    if args.collect_point_mass:
        name, *labelled = args.collect_point_mass
        for path in collect_point_mass(name, labelled):
            print(f"wrote {_shown(path)}")
        return 0
    if args.collect_evaluations:
        from spalp.experiments.data import evaluation_rows, write_data

        name, kind, folder = args.collect_evaluations
        runs, curves = evaluation_rows(folder, kind)
        for path in write_data(DATA, name, runs, curves):
            print(f"wrote {_shown(path)}")
        return 0
    if args.figures:
        for name, draw in FIGURES.items():
            if pending(name):
                print(f"{name}: pending (data/{AWAITING[name]} not committed yet)")
                continue
            for path in draw():
                print(f"{name}: drew {_shown(path)}")
        return 0
    stale, waiting = [], []
    for name, (doc, _) in BLOCKS.items():
        path = DOCS / doc
        old = path.read_text(encoding="utf-8")
        try:
            if pending(name, old):
                waiting.append(name)
                print(f"{name}: pending (data/{AWAITING[name]} not committed yet)")
                continue
            new = regenerate(name, old)
        except (OSError, ValueError) as exc:
            print(f"results-check: {path}: block {name}: {exc}", file=sys.stderr)
            return 2
        if new == old:
            continue
        if args.write:
            path.write_text(new, encoding="utf-8")
            print(f"rewrote block {name} of {_shown(path)}")
        else:
            stale.append(name)
            diff = difflib.unified_diff(old.splitlines(), new.splitlines(), str(path),
                                        f"{path} (from the data)", lineterm="", n=1)  # fmt: skip
            print("\n".join(list(diff)[:40]), file=sys.stderr)
    if stale:
        print(f"results-check: {len(stale)} block(s) differ from their data: {', '.join(stale)}; "
              "run python scripts/results_docs.py --write", file=sys.stderr)  # fmt: skip
        return 1
    print(f"results-check: {len(BLOCKS) - len(waiting)} block(s) equal to their data"
          + (f", {len(waiting)} pending" if waiting else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
