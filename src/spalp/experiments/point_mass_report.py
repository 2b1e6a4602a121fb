"""The point-mass comparison as data and as the report its plan asks for.

:func:`collect` turns the finished runs under ``OUT/runs`` into one row per run (the columns of
:mod:`spalp.experiments.data`, then the metrics of ``docs/results/point_mass_plan.md``) and the
curve points of every evaluation; :func:`report` makes the Markdown tables from those rows alone,
so ``scripts/results_docs.py`` regenerates them from the committed CSV. The metrics per run:

- ``final_target_return`` / ``final_target_success``: the last evaluation's target-set mean
  discounted return / success rate (%); ``final_uniform_return`` / ``final_uniform_success``
  likewise on the uniform set;
- ``mean_target_return`` / ``mean_target_success``: the mean over all evaluations;
- ``solved``: 1.0 when ``final_target_success >= 50`` (%), else 0.0;
- ``teacher_<name>``: the final teacher's metrics (an SB3 run's teacher: that of its last
  complete checkpoint; descriptive, not tested: SPDL's
  ``teacher_kl_to_target`` and ``teacher_alpha``, the ALP teachers' ``teacher_n_fits``, ...).
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np

from spalp.experiments.data import read_data, write_data
from spalp.experiments.stats import compare_family, holm, mean_interval
from spalp.records import (
    CHECKPOINTS,
    EVALUATION,
    TEACHER_STATE,
    find_runs,
    read_csv,
    read_json,
    read_run,
)

__all__ = ["NEURAL_PRIMARY", "PRIMARY", "SOLVED", "ZOO_PRIMARY", "collect", "primary_table",
           "replication", "report", "run_table", "same_runs", "write_outputs"]

#: A run solves the target gate when its final target success rate (%) is at least this.
SOLVED = 50.0
COLUMNS = {"target_return": "mean_discounted_return_target",
           "target_success": "success_rate_target",
           "uniform_return": "mean_discounted_return_uniform",
           "uniform_success": "success_rate_uniform"}  # fmt: skip
#: The plan's primary pairs (docs/results/point_mass_plan.md).
PRIMARY = (("spalp", "alp-gmm"), ("alp-gmm", "random"), ("spdl", "random"), ("spdl", "alp-gmm"))
#: The primary pairs of the teacher zoo (the plan's addendum 2), on the same two metrics.
ZOO_PRIMARY = (("currot", "spdl"), ("currot", "random"), ("adr", "random"))
#: The primary pairs of the neural teachers (the plan's addendum 3), on the same two metrics.
NEURAL_PRIMARY = (("goal-gan", "random"), ("setter-solver", "random"))
#: Random splits of the permutation test.
N_PERMUTATIONS = 100_000
#: The metrics compared pair by pair (``solved`` by Fisher's exact test, the others by Welch).
METRICS = ("final_target_return", "solved", "mean_target_return", "mean_target_success")


def _row(root: Path, path: Path) -> tuple[dict[str, Any], list[dict[str, Any]]] | None:
    record = read_run(path)
    if record.summary is None or record.kind != "point-mass":
        return None
    files = path if (path / EVALUATION).is_file() else path / "train"  # a sweep run's training
    settings = read_json(files / "run.json")
    cols = read_csv(files / EVALUATION, ("step", *COLUMNS.values()))
    run = path.relative_to(root).as_posix()
    row: dict[str, Any] = {
        "run": run, "split": "all", "kind": "point-mass", "env": "point-mass",
        "teacher": record.teacher, "teacher_name": record.teacher_name,
        "teacher_options": json.dumps(settings.get("teacher_options", {}), sort_keys=True,
                                      separators=(",", ":")),
        "env_options": "{}", "seed": record.seed, "budget": int(cols["step"][-1]),
    }  # fmt: skip
    for name, column in COLUMNS.items():
        row[f"final_{name}"] = float(cols[column][-1])
        row[f"mean_{name}"] = float(np.mean(cols[column]))
    row["solved"] = 1.0 if row["final_target_success"] >= SOLVED else 0.0
    row.update(_teacher_metrics(path))
    points = [{"run": run, "split": "all", "x": int(x), "metric": name, "value": float(v)}
              for name, column in COLUMNS.items()
              for x, v in zip(cols["step"], cols[column], strict=True)]  # fmt: skip
    return row, points


def _teacher_metrics(path: Path) -> dict[str, float]:
    """The final teacher's :meth:`~spalp.teachers.Teacher.metrics` as ``teacher_<name>``
    (descriptive: SPDL's KL to the target and alpha, ALP-GMM's fits, ...; finite values only)."""
    from spalp.teachers import Teacher

    state = path / TEACHER_STATE
    if not state.is_file():  # an SB3 run keeps its teacher in its checkpoints only
        state = _checkpointed_teacher(path / "train" / CHECKPOINTS)
        if state is None:
            return {}
    metrics = Teacher.load(state).metrics()
    return {f"teacher_{k}": float(v) for k, v in metrics.items() if np.isfinite(v)}


def collect(out: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``(run rows, curve points)`` of the finished point-mass runs under ``out/runs``."""
    root = Path(out) / "runs"
    rows, curves = [], []
    for path in find_runs(root):
        got = _row(root, path)
        if got is not None:
            rows.append(got[0])
            curves += got[1]
    if not rows:
        raise ValueError(f"no finished point-mass run under {root}")
    return rows, curves


def _checkpointed_teacher(save_dir: Path) -> Path | None:
    """The teacher file of the last complete checkpoint in ``save_dir`` (an SB3 run's final
    teacher), ``None`` without one."""
    from spalp.rl.checkpoints import latest_checkpoint

    latest = latest_checkpoint(save_dir) if save_dir.is_dir() else None
    return None if latest is None else Path(latest["teacher"])


def _groups(rows: list[dict[str, Any]], metric: str) -> dict[str, np.ndarray]:
    out: dict[str, list[float]] = {}
    for row in sorted(rows, key=lambda r: (r["teacher_name"], int(r["seed"]))):
        out.setdefault(str(row["teacher_name"]), []).append(float(row[metric]))
    return {k: np.array(v) for k, v in out.items()}


def _teacher_table(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| teacher | n | final target return [95 % BCa] | mean target return [95 % BCa] | "
             "solved | mean target success % [95 % BCa] | final uniform return | final "
             "uniform success % |", "|---|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    groups = {m: _groups(rows, m) for m in (*METRICS, "final_uniform_return",
                                            "final_uniform_success")}  # fmt: skip
    for teacher, final in groups["final_target_return"].items():
        cells = []
        for metric in ("final_target_return", "mean_target_return", "mean_target_success"):
            v = groups[metric][teacher]
            low, high = mean_interval(v)
            cells.append(f"{v.mean():.2f} [{low:.2f}, {high:.2f}]")
        solved = groups["solved"][teacher]
        lines.append(
            f"| {teacher} | {final.size} | {cells[0]} | {cells[1]} | {int(solved.sum())}/"
            f"{solved.size} | {cells[2]} | {groups['final_uniform_return'][teacher].mean():.2f} "
            f"| {groups['final_uniform_success'][teacher].mean():.1f} |"
        )
    return lines


def _solved_cell(groups: dict[str, np.ndarray], a: str, b: str) -> str:
    return f"{int(groups[a].sum())}/{groups[a].size} vs {int(groups[b].sum())}/{groups[b].size}"


def _fisher_ps(groups: dict[str, np.ndarray], pairs: list[tuple[str, str]]) -> list[float]:
    """Fisher's exact two-sided p of solved / not solved, per pair."""
    from scipy import stats

    ps = []
    for a, b in pairs:
        x, y = groups[a], groups[b]
        table = [[int(x.sum()), int(x.size - x.sum())], [int(y.sum()), int(y.size - y.sum())]]
        ps.append(float(stats.fisher_exact(table).pvalue))
    return ps


def _fisher_family(groups: dict[str, np.ndarray], pairs: list[tuple[str, str]],
                   primary: tuple = PRIMARY) -> list[str]:  # fmt: skip
    lines = ["| pair | solved | Fisher p | Holm p |", "|---|---:|---:|---:|"]
    ps = _fisher_ps(groups, pairs)
    for (a, b), p, ph in zip(pairs, ps, holm(ps), strict=True):
        mark = " (primary)" if (a, b) in primary else ""
        lines.append(f"| {a} - {b}{mark} | {_solved_cell(groups, a, b)} | {p:.3g} | {ph:.3g} |")
    return lines


def _welch_family(groups: dict[str, np.ndarray], pairs: list[tuple[str, str]],
                  primary: tuple = PRIMARY) -> list[str]:  # fmt: skip
    family = compare_family({f"{a} - {b}": (groups[a], groups[b]) for a, b in pairs})
    lines = ["| pair | difference [95 % BCa] | Welch p | Holm p | permutation p |",
             "|---|---:|---:|---:|---:|"]  # fmt: skip
    for (a, b), c in zip(pairs, family.values(), strict=True):
        mark = " (primary)" if (a, b) in primary else ""
        perm = _permutation_p(groups[a], groups[b])
        lines.append(f"| {a} - {b}{mark} | {c.difference:+.2f} [{c.low:.2f}, {c.high:.2f}] | "
                     f"{c.p:.3g} | {c.p_holm:.3g} | {perm:.3g} |")  # fmt: skip
    return lines


def _permutation_p(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided permutation test of the difference of means, :data:`N_PERMUTATIONS` random
    splits from ``default_rng(0)`` (20 + 20 seeds have 1.4e11 splits: too many to enumerate)."""
    from scipy import stats

    if a.size < 2 or b.size < 2:
        return float("nan")
    if np.ptp(np.concatenate([a, b])) == 0:
        return 1.0
    res = stats.permutation_test(
        (a, b), lambda x, y, axis: np.mean(x, axis=axis) - np.mean(y, axis=axis),
        permutation_type="independent", n_resamples=N_PERMUTATIONS, vectorized=True,
        random_state=np.random.default_rng(0),
    )  # fmt: skip
    return float(res.pvalue)


def _pairs(teachers: list[str]) -> list[tuple[str, str]]:
    """Every pair of ``teachers``, each in the order of a primary pair where it is one."""
    pairs = []
    for a, b in itertools.combinations(teachers, 2):
        pairs.append((a, b) if (b, a) not in PRIMARY + ZOO_PRIMARY + NEURAL_PRIMARY else (b, a))
    return pairs


#: The final teachers' metrics the report describes (median [min, max] over seeds), if present.
DESCRIBED = ("teacher_n_fits", "teacher_kl_to_target", "teacher_alpha", "teacher_n_updates",
             "teacher_n_rejected", "teacher_mean_gate_position", "teacher_mean_gate_width",
             "teacher_mean_friction")  # fmt: skip


def _described(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["The final teachers (descriptive, not tested): median [min, max] over seeds.", "",
             "| teacher | metric | median [min, max] |", "|---|---|---:|"]  # fmt: skip
    for teacher in sorted({str(r["teacher_name"]) for r in rows}):
        own = [r for r in rows if r["teacher_name"] == teacher]
        for key in DESCRIBED:
            v = np.array([r[key] for r in own if key in r])
            if v.size:
                lines.append(f"| {teacher} | {key[8:]} | {np.median(v):.3g} "
                             f"[{v.min():.3g}, {v.max():.3g}] |")  # fmt: skip
    return lines


#: The final teacher's metrics :func:`run_table` shows per run, where a run has them.
RUN_TEACHER = ("teacher_mean_gate_position", "teacher_mean_gate_width", "teacher_kl_to_target",
               "teacher_alpha")  # fmt: skip


def run_table(rows: list[dict[str, Any]], curves: dict) -> list[str]:
    """Every run, by teacher and seed: final target return and success (%), the highest target
    success (%) at any evaluation (from ``curves``, :func:`spalp.experiments.data.read_curves`
    of the ``target_success`` metric), final uniform success (%) and the final teacher's
    :data:`RUN_TEACHER` metrics (``-`` where a teacher has none)."""
    lines = ["| teacher | seed | final target return | final target success % | highest target "
             "success % | final uniform success % | gate position | gate width | KL to target "
             "| alpha (SPDL: KL weight; SPALP: squashing a) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in sorted(rows, key=lambda r: (r["teacher_name"], int(r["seed"]))):
        _, success = curves[(r["split"], r["run"])]
        extra = [f"{r[k]:.3g}" if k in r else "-" for k in RUN_TEACHER]
        lines.append(f"| {r['teacher_name']} | {r['seed']} | {r['final_target_return']:.2f} | "
                     f"{r['final_target_success']:.0f} | {success.max():.0f} | "
                     f"{r['final_uniform_success']:.0f} | {' | '.join(extra)} |")  # fmt: skip
    return lines


def report(rows: list[dict[str, Any]], primary: tuple = PRIMARY) -> str:
    """The plan's tables (Markdown) from the run rows alone, teachers by their registered names
    (the pairs of ``primary`` marked; options are the profile's, one set per teacher)."""
    teachers = sorted({str(r["teacher_name"]) for r in rows})
    pairs = _pairs(teachers)
    lines = ["Per teacher (means over seeds):", "", *_teacher_table(rows)]
    for metric in METRICS if len(teachers) > 1 else ():
        groups = _groups(rows, metric)
        lines += ["", f"**{metric}**, every pair (Holm over the {len(pairs)} pairs):", ""]
        family = _fisher_family if metric == "solved" else _welch_family
        lines += family(groups, pairs, primary)
    lines += ["", *_described(rows)]
    return "\n".join(lines) + "\n"


#: The plan's primary metrics.
PRIMARY_METRICS = ("final_target_return", "solved")


def _primary_results(rows: list[dict[str, Any]], metric: str,
                     primary: tuple = PRIMARY) -> dict[tuple[str, str], tuple]:  # fmt: skip
    """Per pair of ``primary``: ``(cell text, difference, Holm p)``, Holm over every pair of the
    rows' teachers for the metric as the plan says (Fisher's test for ``solved``, Welch for the
    others)."""
    groups = _groups(rows, metric)
    pairs = _pairs(sorted(groups))
    if metric == "solved":
        cells = {(a, b): (_solved_cell(groups, a, b), groups[a].mean() - groups[b].mean())
                 for a, b in pairs}  # fmt: skip
        holm_ps = dict(zip(pairs, holm(_fisher_ps(groups, pairs)), strict=True))
    else:
        family = compare_family({f"{a} - {b}": (groups[a], groups[b]) for a, b in pairs})
        cells, holm_ps = {}, {}
        for pair, c in zip(pairs, family.values(), strict=True):
            cells[pair] = (f"{c.difference:+.2f} [{c.low:.2f}, {c.high:.2f}]", c.difference)
            holm_ps[pair] = c.p_holm
    return {pair: (*cells[pair], holm_ps[pair]) for pair in primary if pair in cells}


def _verdict(first: tuple, second: tuple) -> str:
    sig = [r[2] < 0.05 for r in (first, second)]
    if all(sig) and np.sign(first[1]) == np.sign(second[1]):
        return "replicated"
    if not any(sig):
        return "not significant in either"
    return "**not replicated**"


def replication(first: list[dict[str, Any]], second: list[dict[str, Any]]) -> str:
    """The plan's primary pairs and metrics in the first run set and in its replication, side
    by side, each marked as replicated (significant after Holm in both, the same direction),
    not significant in either, or not replicated."""
    lines = ["| metric | pair | first run [95 % BCa] | Holm p | replication [95 % BCa] | "
             "Holm p | verdict |", "|---|---|---:|---:|---:|---:|---|"]  # fmt: skip
    for metric in PRIMARY_METRICS:
        a, b = _primary_results(first, metric), _primary_results(second, metric)
        for pair in PRIMARY:
            if pair in a and pair in b:
                lines.append(f"| {metric} | {pair[0]} - {pair[1]} | {a[pair][0]} | "
                             f"{a[pair][2]:.3g} | {b[pair][0]} | {b[pair][2]:.3g} | "
                             f"{_verdict(a[pair], b[pair])} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def primary_table(rows: list[dict[str, Any]], primary: tuple = ZOO_PRIMARY) -> str:
    """The pairs of ``primary`` on the plan's primary metrics, Holm over every pair of the rows'
    teachers (28 for eight), each said to differ significantly or not."""
    n_pairs = len(_pairs(sorted({str(r["teacher_name"]) for r in rows})))
    lines = [f"| metric | pair | difference [95 % BCa] or solved | Holm p ({n_pairs} pairs) | "
             "significant |", "|---|---|---:|---:|---|"]  # fmt: skip
    for metric in PRIMARY_METRICS:
        for (a, b), (cell, _, p) in _primary_results(rows, metric, primary).items():
            lines.append(f"| {metric} | {a} - {b} | {cell} | {p:.3g} | "
                         f"{'yes' if p < 0.05 else 'no'} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def same_runs(first: list[dict[str, Any]], second: list[dict[str, Any]]) -> str:
    """Per teacher of ``second`` also in ``first``: how many of its runs (matched by teacher and
    seed) have every column equal in both data sets (the columns the two share: a teacher metric
    only a new teacher reports is blank in the others' rows)."""
    index = {(r["teacher_name"], int(r["seed"])): r for r in first}
    shared = set(first[0]) & set(second[0]) if first and second else set()
    lines = ["| teacher | runs | in both | every column equal |", "|---|---:|---:|---:|"]
    for teacher in sorted({str(r["teacher_name"]) for r in second}):
        own = [r for r in second if r["teacher_name"] == teacher]
        both = [(index[(teacher, int(r["seed"]))], r) for r in own
                if (teacher, int(r["seed"])) in index]  # fmt: skip
        if both:
            equal = sum(all(a[k] == b[k] for k in shared) for a, b in both)
            lines.append(f"| {teacher} | {len(own)} | {len(both)} | {equal} |")
    return "\n".join(lines) + "\n"


def write_outputs(out: Path) -> Path:
    """Write ``out/data/point_mass_jax*.csv`` and ``out/report.md``; returns the report path."""
    from spalp._atomic import atomic_write_text
    from spalp.experiments.point_mass import DATA_NAME

    rows, curves = collect(out)
    written = write_data(Path(out) / "data", DATA_NAME, rows, curves)
    text = "# Point mass, jax-ppo: the comparison\n\n" + report(read_data(written[0]))
    return atomic_write_text(Path(out) / "report.md", text)
