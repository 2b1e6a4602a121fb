"""``spalp reproduce beyond``: SPALP's proposed improvements against the best-tuned ALP-GMM.

An honest protocol in two phases, both through the sweep machinery (resumable, any backend):

1. **Tuning.** Every variant (ALP-GMM, SPALP, SPALP with a ladder bound, SPALP with a scale-free
   ALP column) has a grid of option
   values of the *same size* (the same tuning budget for the baseline as for SPALP). Every grid
   point runs on every configuration with the **tuning seeds** (100-109); per (variant,
   configuration) the grid point with the best mean final % mastered is chosen.
2. **Held out.** The chosen point of each variant runs on the **held-out seeds** (0-9), never used
   for choosing. Each variant is compared with the chosen ALP-GMM of its configuration: the mean
   difference, its 95 % bootstrap interval and Welch's p, Holm-corrected over the family
   (:mod:`spalp.experiments.stats`). The report gives the held-out mean ± SE of every variant,
   and where most values of a comparison tie (e.g. most seeds at 100 %), the runs at 100 % per
   side and the exact permutation test of the difference of means.

The configurations are Table 1's eight rows and the harder rows of ``docs/results/harder_toy.md``
(calibrated with random and ALP-GMM only). ``--quick`` runs a small version (two rows, two seeds
per phase, short runs, two grid points) in a few minutes.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spalp.experiments.runs import RunSpec
from spalp.experiments.stats import (
    Comparison,
    compare_family,
    mostly_tied,
    permutation_p,
    share_at,
)
from spalp.experiments.table1 import TOY_CONFIGS, env_label

__all__ = [
    "PROTOCOL",
    "QUICK_PROTOCOL",
    "Protocol",
    "choose",
    "compare_heldout",
    "heldout_specs",
    "heldout_values",
    "mostly_tied",
    "only_rows",
    "tuning_specs",
]

#: Harder rows (docs/results/harder_toy.md): label -> HypercubeEnv options.
HARDER = {
    "d2c20": {"dims": 2, "cubes_per_dim": 20},
    "d3c8": {"dims": 3, "cubes_per_dim": 8},
    "d2c20t4": {"dims": 2, "cubes_per_dim": 20, "task_dims": 4},
}


def _configs() -> dict[str, dict[str, Any]]:
    rows = {
        env_label(d, growth, tl): {"dims": d, "cubes_per_dim": n, "growth": growth,
                                   "transfer": tl}
        for d, n, growth, tl in TOY_CONFIGS
    }  # fmt: skip
    return {**rows, **{k: {"growth": "linear", "transfer": False, **v} for k, v in HARDER.items()}}


@dataclass(frozen=True)
class Protocol:
    """What the protocol runs: variants -> (teacher, fixed options, grid), rows, seeds, length."""

    variants: dict[str, tuple[str, dict[str, Any], dict[str, list[Any]]]]
    configs: dict[str, dict[str, Any]]
    tuning_seeds: tuple[int, ...]
    heldout_seeds: tuple[int, ...]
    episodes: int

    def points(self, variant: str) -> list[dict[str, Any]]:
        """The grid points (option dicts) of ``variant``, fixed options included."""
        _, fixed, grid = self.variants[variant]
        keys = sorted(grid)
        return [{**fixed, **dict(zip(keys, vals, strict=True))}
                for vals in itertools.product(*(grid[k] for k in keys))]  # fmt: skip


#: The full protocol: 4 grid points per variant (equal budgets), 11 rows, 10 + 10 seeds.
PROTOCOL = Protocol(
    variants={
        "alp-gmm": ("alp-gmm", {}, {"max_history": [None, 2000], "alp_scale": ["none", "max"]}),
        "spalp": ("spalp", {}, {"reward_bound": [-0.05, -0.2], "max_history": [None, 2000]}),
        "spalp-ladder": (
            "spalp", {"reward_bound": -0.2},
            {"ladder_step": [0.1, 0.2], "max_history": [None, 2000]},
        ),
        # SPALP with the scale-free ALP column (the squashed ALPs divided by their maximum).
        "spalp-scaled": (
            "spalp", {"alp_scale": "max"},
            {"reward_bound": [-0.05, -0.2], "max_history": [None, 2000]},
        ),
    },
    configs=_configs(),
    tuning_seeds=tuple(range(100, 110)),
    heldout_seeds=tuple(range(10)),
    episodes=40_000,
)
#: ``--quick``: 2 grid points per variant, 2 rows, 2 + 2 seeds, 4000 episodes.
QUICK_PROTOCOL = Protocol(
    variants={
        "alp-gmm": ("alp-gmm", {}, {"max_history": [None, 2000]}),
        "spalp": ("spalp", {}, {"reward_bound": [-0.05, -0.2]}),
        "spalp-ladder": ("spalp", {"reward_bound": -0.2}, {"ladder_step": [0.1, 0.2]}),
    },
    configs={k: v for k, v in _configs().items() if k in ("d2-linear-notl", "d2c20")},
    tuning_seeds=(100, 101),
    heldout_seeds=(0, 1),
    episodes=4000,
)


def only_rows(p: Protocol, rows: Sequence[str]) -> Protocol:
    """``p`` restricted to ``rows`` (``ValueError`` naming an unknown or repeated row, or no
    row, and the known ones)."""
    known = ", ".join(p.configs)
    if isinstance(rows, str) or not isinstance(rows, Sequence) or not rows:
        raise ValueError(f"rows (--rows) must be a non-empty list of rows, got {rows!r}; "
                         f"rows: {known}")  # fmt: skip
    unknown = [r for r in rows if not isinstance(r, str) or r not in p.configs]
    if unknown:
        raise ValueError(f"unknown row(s) {unknown}; rows: {known}")
    repeated = sorted({r for i, r in enumerate(rows) if r in rows[:i]})
    if repeated:
        raise ValueError(
            f"rows (--rows) {list(rows)} repeat {repeated}: give each row once; rows: {known}"
        )
    configs = {r: p.configs[r] for r in rows}
    return Protocol(p.variants, configs, p.tuning_seeds, p.heldout_seeds, p.episodes)


def _label(variant: str, options: dict[str, Any], fixed: dict[str, Any]) -> str:
    varied = {k: v for k, v in sorted(options.items()) if fixed.get(k, object()) != v}
    return variant + "".join(f"-{k}{v}" for k, v in varied.items())


def _spec(p: Protocol, variant: str, options: dict[str, Any], config: str, seed: int) -> RunSpec:
    name, fixed, _ = p.variants[variant]
    return RunSpec(
        kind="toy", env=dict(p.configs[config]), teacher={"name": name, "options": options},
        seed=seed, episodes=p.episodes,
        labels={"env": config, "teacher": _label(variant, options, fixed)},
    )  # fmt: skip


def tuning_specs(p: Protocol) -> list[RunSpec]:
    """Phase 1: every grid point of every variant on every row, tuning seeds."""
    return [
        _spec(p, v, options, c, s)
        for v in p.variants for options in p.points(v) for c in p.configs for s in p.tuning_seeds
    ]  # fmt: skip


def choose(p: Protocol, summaries: Sequence[dict[str, Any]]) -> dict[tuple[str, str], dict]:
    """Per (variant, row): the grid point with the best mean final % mastered on tuning seeds
    (the first grid point on a tie)."""
    scores: dict[tuple[str, str], list[float]] = {}
    for s in summaries:
        scores.setdefault((s["labels"]["env"], s["labels"]["teacher"]), []).append(
            float(s["final_mastered"])
        )
    chosen = {}
    for v in p.variants:
        _, fixed, _ = p.variants[v]
        for c in p.configs:
            means = [(np.mean(scores.get((c, _label(v, o, fixed)), [np.nan])), i, o)
                     for i, o in enumerate(p.points(v))]  # fmt: skip
            best = max(means, key=lambda t: (-np.inf if np.isnan(t[0]) else t[0], -t[1]))
            chosen[(v, c)] = best[2]
    return chosen


def heldout_specs(p: Protocol, chosen: dict[tuple[str, str], dict]) -> list[RunSpec]:
    """Phase 2: each variant's chosen point on its row, held-out seeds."""
    return [_spec(p, v, o, c, s) for (v, c), o in chosen.items() for s in p.heldout_seeds]


def heldout_values(
    p: Protocol, summaries: Sequence[dict[str, Any]]
) -> dict[tuple[str, str], list[float]]:
    """``(row, variant)`` -> the final % mastered of its held-out runs (in ``summaries`` order)."""
    values: dict[tuple[str, str], list[float]] = {}
    for s in summaries:
        label = s["labels"]["teacher"]
        variant = max((v for v in p.variants if label == v or label.startswith(v + "-")), key=len)
        values.setdefault((s["labels"]["env"], variant), []).append(float(s["final_mastered"]))
    return values


def compare_heldout(
    p: Protocol, summaries: Sequence[dict[str, Any]]
) -> dict[str, Comparison]:
    """``"<row> | <variant>"`` -> the variant against the row's chosen ALP-GMM, Holm-corrected."""
    values = heldout_values(p, summaries)
    pairs = {
        f"{c} | {v}": (values[(c, v)], values[(c, "alp-gmm")])
        for c in p.configs for v in p.variants
        if v != "alp-gmm" and (c, v) in values and (c, "alp-gmm") in values
    }  # fmt: skip
    return compare_family(pairs)


def _mean_se(values: Sequence[float]) -> str:
    v = np.asarray(values, dtype=np.float64)
    if v.size < 2:
        return f"{v.mean():.2f} ± n/a"
    return f"{v.mean():.2f} ± {v.std(ddof=1) / np.sqrt(v.size):.2f}"


def _means_lines(p: Protocol, values: dict[tuple[str, str], list[float]]) -> list[str]:
    variants = list(p.variants)
    lines = ["", "Held-out final % mastered (mean ± SE over the held-out seeds), per row and "
             "variant (each variant at its chosen options):", "",
             "| row | " + " | ".join(variants) + " |", "|---|" + "---:|" * len(variants)]
    for c in p.configs:
        cells = [_mean_se(values[(c, v)]) if (c, v) in values else "" for v in variants]
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return lines


def _ties_lines(
    family: dict[str, Comparison], values: dict[tuple[str, str], list[float]]
) -> list[str]:
    lines = ["", "Comparisons where most values tie (one value holds more than half of the pooled "
             "held-out values, not all): the runs at 100 % mastered per side and the exact "
             "permutation test of the difference of means (every split of the pooled values; "
             "two-sided, not corrected). A bootstrap interval of such a comparison depends on "
             "which seeds hold the few other values; these do not:", ""]  # fmt: skip
    rows = []
    for name, r in family.items():
        row, variant = name.split(" | ")
        a, b = values[(row, variant)], values[(row, "alp-gmm")]
        if not mostly_tied(a, b):
            continue
        (ka, na), (kb, nb) = share_at(a), share_at(b)
        rows.append(f"| {row} | {variant} | {r.difference:+.2f} | {ka}/{na} | {kb}/{nb} | "
                    f"{permutation_p(a, b):.3g} |")  # fmt: skip
    if not rows:
        return [*lines, "none."]
    return [*lines, "| row | variant | difference | at 100 % (variant) | at 100 % (alp-gmm) | "
            "exact permutation p |", "|---|---|---:|---:|---:|---:|", *rows]


def report(p: Protocol, chosen: dict, heldout: Sequence[dict[str, Any]], command: str) -> str:
    """The Markdown report: chosen options, held-out means (mean ± SE), differences with
    intervals and Holm-corrected Welch tests, then the comparisons where most values tie with
    the runs at 100 % and the exact permutation test."""
    family = compare_heldout(p, heldout)
    values = heldout_values(p, heldout)
    lines = [
        "# SPALP beyond the paper: held-out comparison", "", f"Produced by `{command}`.", "",
        f"Tuning seeds {list(p.tuning_seeds)}, held-out seeds {list(p.heldout_seeds)}, "
        f"{p.episodes} episodes per run. Options chosen on the tuning seeds only:", "",
        "| row | variant | chosen options |", "|---|---|---|",
    ]  # fmt: skip
    lines += [f"| {c} | {v} | `{json.dumps(o, sort_keys=True)}` |" for (v, c), o in chosen.items()]
    lines += _means_lines(p, values)
    lines += ["", "Held out: variant minus the row's best-tuned ALP-GMM (final % mastered), 95 % "
              "bootstrap interval, Welch p, Holm-corrected p over the family:", "",
              "| row | variant | difference | 95 % interval | p | p (Holm) |",
              "|---|---|---:|---|---:|---:|"]  # fmt: skip
    for name, r in family.items():
        row, variant = name.split(" | ")
        lines.append(f"| {row} | {variant} | {r.difference:+.2f} | [{r.low:+.2f}, {r.high:+.2f}] "
                     f"| {r.p:.3g} | {r.p_holm:.3g} |")  # fmt: skip
    wins = [n for n, r in family.items() if r.significant and r.difference > 0]
    losses = [n for n, r in family.items() if r.significant and r.difference < 0]
    lines += ["", f"Significantly better than the best-tuned ALP-GMM (Holm p < 0.05): "
              f"{', '.join(wins) or 'none'}; significantly worse: {', '.join(losses) or 'none'}."]
    lines += _ties_lines(family, values)
    return "\n".join(lines) + "\n"


class PhaseFailedError(RuntimeError):
    """Runs of a phase of the protocol failed: nothing after it can be judged."""

    def __init__(self, phase: str, failures: Sequence[tuple[RunSpec, str]], where: Path):
        self.failures = list(failures)
        first = f"{failures[0][0].relpath}: {failures[0][1]}" if failures else "?"
        super().__init__(
            f"{len(failures)} {phase} run(s) failed (first: {first}); their tracebacks are in "
            f"{where}/runs/<run>/failed.json; remove those failed.json files and rerun the same "
            "command to retry them"
        )


def run_protocol(p: Protocol, out: Path, *, jobs: int | None, progress: bool, command: str) -> Path:
    """Both phases into ``out/tuning`` and ``out/heldout``; writes and returns ``out/beyond.md``."""
    from spalp._atomic import atomic_write_text
    from spalp._paths import safe_dir
    from spalp.experiments import toy  # noqa: F401 (registers the toy run kind)
    from spalp.experiments.sweep import run_sweep

    # Each phase is a sweep directory of its own below out: never a link left there.
    tuning_dir, heldout_dir = (safe_dir(out, out / name) for name in ("tuning", "heldout"))
    tuning = run_sweep(tuning_specs(p), tuning_dir, jobs=jobs, progress=progress)
    if not tuning.ok:
        raise PhaseFailedError("tuning", tuning.failures, tuning_dir)
    chosen = choose(p, tuning.summaries)
    heldout = run_sweep(heldout_specs(p, chosen), heldout_dir, jobs=jobs, progress=progress)
    if not heldout.ok:
        raise PhaseFailedError("held-out", heldout.failures, heldout_dir)
    return atomic_write_text(out / "beyond.md", report(p, chosen, heldout.summaries, command))
