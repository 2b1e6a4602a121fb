"""The point-mass teacher comparison: curves with bootstrap intervals and a Markdown report.

    python scripts/point_mass_report.py runs/point-mass --out docs/results/point_mass

Reads every run of a ``spalp sweep`` directory of kind ``point-mass`` (through
``spalp.records``), and writes into ``--out``:

- ``curves.png``: per teacher, the mean over seeds of the target set's mean discounted return and
  success rate, and the uniform set's mean discounted return, over env steps, with 95 %
  percentile-bootstrap intervals of the mean (10 000 resamples of the seeds, per evaluation step);
- ``report.md``: per teacher, the final (last evaluation) and the area-under-curve (mean over all
  evaluations) target discounted return and success rate, mean with a 95 % BCa bootstrap interval;
  then every pair of teachers compared on the final target return: mean difference, its 95 % BCa
  interval, Welch's p and Holm's correction over all pairs, and the pairs whose interval excludes 0
  (uncorrected); then every run (final target and uniform return and success rate, the highest
  target success rate at any evaluation); per teacher the final uniform success rate, the runs
  that solve the target (final target success >= 50 %) and the runs with any target success;
  the post-hoc look at the solving runs (Fisher's exact test of the teacher with the most of
  them against the others, and the chance that some teacher holds that many under no teacher
  effect, which accounts for picking that teacher after looking); and the final state of every
  SPDL run's context distribution (mean, std, KL to the target, alpha) from its last teacher
  checkpoint.

Only finished runs (with ``summary.json``) count; the number of seeds per teacher is in the table.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

from spalp.experiments.stats import compare_family, max_group_p
from spalp.records import RunRecord, find_runs, read_run
from spalp.records.files import checkpoint_steps

TARGET = "mean_discounted_return_target"
SUCCESS = "success_rate_target"
UNIFORM = "mean_discounted_return_uniform"
UNIFORM_SUCCESS = "success_rate_uniform"
#: A run solves the target gate when its final target success rate (%) is at least this.
SOLVED = 50.0
PANELS = ((TARGET, "target: mean discounted return"), (SUCCESS, "target: success rate (%)"),
          (UNIFORM, "uniform: mean discounted return"))  # fmt: skip


def load_records(sweep: Path) -> dict[str, list[RunRecord]]:
    """``{teacher label: [finished point-mass runs]}`` (teachers in sweep order)."""
    runs: dict[str, list[RunRecord]] = {}
    for path in find_runs(sweep):
        record = read_run(path)
        if record.kind == "point-mass" and record.summary is not None:
            runs.setdefault(record.teacher, []).append(record)
    if not runs:
        raise SystemExit(f"no finished point-mass run under {sweep}")
    return runs


def load(sweep: Path) -> dict[str, list[dict[str, np.ndarray]]]:
    """``{teacher label: [evaluation columns of each finished run]}`` (teachers in sweep order)."""
    return {t: [r.evaluation() for r in rs] for t, rs in load_records(sweep).items()}


def _bootstrap_band(values: np.ndarray, rng: np.random.Generator, n: int = 10_000) -> np.ndarray:
    """``(2, steps)`` percentile-bootstrap 95 % interval of the mean over seeds (rows)."""
    idx = rng.integers(0, len(values), size=(n, len(values)))
    means = values[idx].mean(axis=1)  # (n, steps)
    return np.percentile(means, [2.5, 97.5], axis=0)


def plot(runs: dict[str, list[dict[str, np.ndarray]]], out_png: Path) -> Path:
    """The three panels of ``curves.png`` (see the module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    rng = np.random.default_rng(0)
    fig, axes = plt.subplots(1, len(PANELS), figsize=(5.2 * len(PANELS), 4.0))
    for ax, (column, title) in zip(axes, PANELS, strict=True):
        for teacher, evals in runs.items():
            n = min(len(e["step"]) for e in evals)
            steps = evals[0]["step"][:n]
            values = np.stack([e[column][:n] for e in evals])
            (line,) = ax.plot(steps, values.mean(axis=0), label=f"{teacher} (n={len(evals)})")
            low, high = _bootstrap_band(values, rng)
            ax.fill_between(steps, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set_title(title)
        ax.set_xlabel("environment steps")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v / 1000:.0f}k"))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize="small", loc="best")
    fig.suptitle("Point mass, PPO: mean over seeds, 95 % bootstrap interval of the mean")
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def _interval(values: np.ndarray) -> tuple[float, float]:
    """95 % BCa bootstrap interval of the mean of ``values`` (the mean twice for fewer than 2
    values or constant ones)."""
    from scipy.stats import bootstrap

    if len(values) < 2 or np.ptp(values) == 0:
        return float(values.mean()), float(values.mean())
    res = bootstrap((values,), np.mean, confidence_level=0.95, n_resamples=10_000,
                    method="BCa", random_state=np.random.default_rng(0))  # fmt: skip
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _cell(values: np.ndarray, digits: int) -> str:
    low, high = _interval(values)
    return f"{values.mean():.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def report(runs: dict[str, list[dict[str, np.ndarray]]], command: str) -> str:
    """The Markdown report (see the module docstring)."""
    final = {t: np.array([e[TARGET][-1] for e in ev]) for t, ev in runs.items()}
    lines = [
        "Produced by `" + command + "`.", "",
        "Per teacher, mean over seeds with a 95 % BCa bootstrap interval; *final* = the last "
        "evaluation, *mean over training* = the mean of all evaluations (area under the curve).",
        "", "| teacher | seeds | final target return | final target success % | "
        "mean over training, target return | final uniform return |",
        "|---|---:|---|---|---|---|",
    ]  # fmt: skip
    for teacher, evals in runs.items():
        succ = np.array([e[SUCCESS][-1] for e in evals])
        auc = np.array([e[TARGET].mean() for e in evals])
        uni = np.array([e[UNIFORM][-1] for e in evals])
        lines.append(f"| {teacher} | {len(evals)} | {_cell(final[teacher], 2)} | "
                     f"{_cell(succ, 1)} | {_cell(auc, 2)} | {_cell(uni, 2)} |")  # fmt: skip
    pairs = {f"{a} - {b}": (final[a], final[b]) for a, b in itertools.combinations(runs, 2)}
    family = compare_family(pairs)
    lines += ["", "Every pair on the final target return (discounted): difference of means, "
              "95 % BCa bootstrap interval, Welch's p, Holm's correction over all pairs:", "",
              "| pair | difference | 95 % interval | p | p (Holm) |", "|---|---:|---|---:|---:|"]
    for name, r in family.items():
        lines.append(f"| {name} | {r.difference:+.2f} | [{r.low:+.2f}, {r.high:+.2f}] | "
                     f"{r.p:.3g} | {r.p_holm:.3g} |")  # fmt: skip
    significant = [n for n, r in family.items() if r.significant]
    lines += ["", "Pairs that differ at Holm p < 0.05: " + (", ".join(significant) or "none") + "."]
    return "\n".join(lines) + "\n"


def _runs_lines(records: dict[str, list[RunRecord]]) -> list[str]:
    lines = ["", "Every run: the final (last) evaluation on the target and the uniform set, and "
             "the highest target success rate of any of its evaluations:", "",
             "| teacher | seed | evaluations | final target return | final target success % | "
             "highest target success % | final uniform return | final uniform success % |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for teacher, recs in records.items():
        for r in sorted(recs, key=lambda r: r.seed):
            e = r.evaluation()
            lines.append(f"| {teacher} | {r.seed} | {len(e['step'])} | {e[TARGET][-1]:.2f} | "
                         f"{e[SUCCESS][-1]:.1f} | {e[SUCCESS].max():.1f} | {e[UNIFORM][-1]:.2f} | "
                         f"{e[UNIFORM_SUCCESS][-1]:.1f} |")  # fmt: skip
    return lines


def _solving_lines(runs: dict[str, list[dict[str, np.ndarray]]]) -> list[str]:
    from scipy.stats import fisher_exact

    solved = {t: sum(e[SUCCESS][-1] >= SOLVED for e in ev) for t, ev in runs.items()}
    lines = ["", "Per teacher: the final uniform success rate (mean over seeds, 95 % BCa "
             f"interval), the runs that solve the target (final target success >= {SOLVED:.0f} "
             "%) and the runs with a target success at any evaluation:", "",
             "| teacher | seeds | final uniform success % | runs solving the target | "
             "runs with any target success |", "|---|---:|---|---:|---:|"]  # fmt: skip
    for t, ev in runs.items():
        uni = np.array([e[UNIFORM_SUCCESS][-1] for e in ev])
        anywhere = sum(e[SUCCESS].max() > 0 for e in ev)
        lines.append(f"| {t} | {len(ev)} | {_cell(uni, 1)} | {solved[t]} | {anywhere} |")
    hits, sizes = sum(solved.values()), [len(ev) for ev in runs.values()]
    lines += [""]
    if not hits:
        return [*lines, "No run solves the target."]
    top = max(solved, key=lambda t: solved[t])
    k, n, total = solved[top], len(runs[top]), sum(sizes)
    fisher = fisher_exact([[k, n - k], [hits - k, total - n - (hits - k)]]).pvalue
    selected = max_group_p(sizes, hits, k)
    return [*lines, f"Post hoc (the teacher picked after seeing which runs solve): {top} has {k} "
            f"of the {hits} solving runs of {total}. Fisher's exact test of {top} against the "
            f"others (as if {top} had been named in advance): p = {fisher:.3g}. The chance that "
            f"some one of the {len(runs)} teachers holds {k} or more of the {hits} solving runs "
            f"under no teacher effect (the p-value of this look, the selection accounted for): "
            f"{selected:.3g}."]  # fmt: skip


def _spdl_lines(records: dict[str, list[RunRecord]]) -> list[str]:
    from spalp.teachers import Teacher

    rows = []
    for teacher, recs in records.items():
        for r in sorted(recs, key=lambda r: r.seed):
            if r.teacher_name != "spdl":
                continue
            steps = checkpoint_steps(r.data_dir / "checkpoints", "teacher")
            if not steps:
                rows.append(f"| {teacher} | {r.seed} | no teacher checkpoint | | | | |")
                continue
            step, path = steps[-1]
            t = Teacher.load(path)
            m = t.metrics()
            names = t.task_space.names
            mean = ", ".join(f"{m[f'mean_{x}']:.2f}" for x in names)
            std = ", ".join(f"{m[f'std_{x}']:.3g}" for x in names)
            rows.append(f"| {teacher} | {r.seed} | {step} | ({mean}) | ({std}) | "
                        f"{m['kl_to_target']:.3g} | {m['alpha']:.3g} |")  # fmt: skip
    if not rows:
        return []
    names = ", ".join(t.task_space.names)
    return ["", f"SPDL's context distribution at its last teacher checkpoint (mean and std of "
            f"({names}), KL(p || mu) to the target distribution, alpha):", "",
            "| teacher | seed | step | mean | std | KL to target | alpha |",
            "|---|---:|---:|---|---|---:|---:|", *rows]  # fmt: skip


def full_report(records: dict[str, list[RunRecord]], command: str) -> str:
    """:func:`report`, then every run, the solving runs' post-hoc look and SPDL's final state."""
    runs = {t: [r.evaluation() for r in rs] for t, rs in records.items()}
    lines = report(runs, command).rstrip("\n").split("\n")
    final = {t: np.array([e[TARGET][-1] for e in ev]) for t, ev in runs.items()}
    family = compare_family(
        {f"{a} - {b}": (final[a], final[b]) for a, b in itertools.combinations(runs, 2)}
    )
    outside = [f"{n} [{r.low:+.2f}, {r.high:+.2f}]" for n, r in family.items()
               if r.low > 0 or r.high < 0]  # fmt: skip
    lines += ["", f"Pairs whose 95 % interval excludes 0 ({len(outside)} of {len(family)}; not "
              "corrected for the number of pairs): " + ("; ".join(outside) or "none") + "."]
    lines += _runs_lines(records) + _solving_lines(runs) + _spdl_lines(records)
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="a spalp sweep directory of point-mass runs")
    parser.add_argument("--out", type=Path, required=True, help="folder of curves.png, report.md")
    parser.add_argument("--no-plot", action="store_true", help="write report.md only")
    args = parser.parse_args(argv)
    records = load_records(args.sweep)
    if not args.no_plot:
        plot({t: [r.evaluation() for r in rs] for t, rs in records.items()},
             args.out / "curves.png")  # fmt: skip
    command = f"python scripts/point_mass_report.py {args.sweep} --out {args.out}"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.md").write_text(full_report(records, command), encoding="utf-8")
    written = "report.md" if args.no_plot else "curves.png and report.md"
    print(f"wrote {written} in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
