"""The paper's Table 1: % mastered hypercubes for every toy configuration and teacher."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from spalp._atomic import atomic_write_bytes
from spalp.experiments.config import (
    EPISODES,
    REWARD_BOUND,
    SEEDS,
    TOY_ENV_SCHEMA,
    TOY_TEACHER_KEYS,
    Field,
    check_distinct,
    check_options,
    check_table,
)
from spalp.experiments.runs import RunSpec
from spalp.experiments.stats import quiet_precision_loss
from spalp.records import parse_teacher_label, teacher_label

__all__ = [
    "FIXED_REWARD_BOUND",
    "PAPER_TABLE1",
    "QUICK",
    "REWARD_BOUNDS",
    "TABLE1_DEFAULTS",
    "TABLE1_FLAGS",
    "TABLE1_SCHEMA",
    "TOY_CONFIGS",
    "env_label",
    "table1_markdown",
    "table1_specs",
]

REWARD_BOUNDS = tuple(round(-0.1 * i, 1) for i in range(1, 10))
#: The a-priori r_b for the "honest" SPALP row: the paper's headline toy value (its appendix),
#: fixed before looking at any of our runs, the same for every configuration.
FIXED_REWARD_BOUND = -0.4

#: (d, cubes per dimension, growth, transfer) of the paper's eight configurations.
TOY_CONFIGS = tuple(
    (d, n, growth, tl)
    for d, n in ((2, 10), (3, 5))
    for growth in ("linear", "sigmoid")
    for tl in (False, True)
)

#: Published numbers: (d, growth, transfer) -> {teacher: (mean, se, r_b or None)}.
PAPER_TABLE1: dict[tuple[int, str, bool], dict[str, tuple[float, float, float | None]]] = {
    (2, "linear", False): {"random": (14.67, 0.17, None), "alp-gmm": (49.89, 1.47, None),
                           "spalp": (53.00, 7.51, -0.3)},
    (2, "linear", True): {"random": (30.70, 0.37, None), "alp-gmm": (80.86, 2.29, None),
                          "spalp": (91.33, 2.19, -0.4)},
    (2, "sigmoid", False): {"random": (26.96, 0.29, None), "alp-gmm": (43.41, 1.62, None),
                            "spalp": (52.33, 6.69, -0.4)},
    (2, "sigmoid", True): {"random": (58.63, 0.57, None), "alp-gmm": (85.26, 1.47, None),
                           "spalp": (91.00, 3.51, -0.5)},
    (3, "linear", False): {"random": (15.47, 0.15, None), "alp-gmm": (47.79, 2.98, None),
                           "spalp": (65.07, 1.48, -0.4)},
    (3, "linear", True): {"random": (57.69, 1.51, None), "alp-gmm": (96.95, 1.56, None),
                          "spalp": (100.00, 0.00, -0.4)},
    (3, "sigmoid", False): {"random": (33.24, 0.79, None), "alp-gmm": (42.79, 1.87, None),
                            "spalp": (52.00, 7.43, -0.9)},
    (3, "sigmoid", True): {"random": (99.82, 0.08, None), "alp-gmm": (92.83, 2.17, None),
                           "spalp": (100.00, 0.00, -0.6)},
}  # fmt: skip


#: The arguments of :func:`table1_specs` (the one schema layer of :mod:`spalp.experiments.config`).
TABLE1_SCHEMA: dict[str, Field] = {
    "seeds": SEEDS,
    "episodes": EPISODES,
    "reward_bounds": replace(REWARD_BOUND, many="list", unique=True),
    "unlock": TOY_ENV_SCHEMA["unlock"],
    "env_options": Field(dict, nullable=True),
    "teacher_options": Field(dict, nullable=True),
}
#: The flags of ``spalp reproduce table1``: ``--n-seeds N`` is a number of seeds (0 .. N-1).
TABLE1_FLAGS: dict[str, Field] = {
    "n_seeds": Field(int, ge=1, le=1000, help="number of seeds"),
    "episodes": EPISODES,
    "reward_bounds": TABLE1_SCHEMA["reward_bounds"],
}
#: ``spalp reproduce table1`` without flags: 3 seeds, 40 000 episodes, r_b -0.1 ... -0.9.
TABLE1_DEFAULTS: dict[str, Any] = {
    "n_seeds": 3,
    "episodes": 40_000,
    "reward_bounds": list(REWARD_BOUNDS),
}
#: ``--quick``: what it changes in :data:`TABLE1_DEFAULTS` (flags given still win).
QUICK: dict[str, Any] = {"n_seeds": 2, "episodes": 10_000, "reward_bounds": [-0.2, -0.4, -0.6]}
#: Environment options that the eight configurations (or ``unlock``) set: option -> who sets it.
TABLE1_ENV_KEYS = {
    "dims": "the table's eight configurations",
    "cubes_per_dim": "the table's eight configurations",
    "growth": "the table's eight configurations",
    "transfer": "the table's eight configurations",
    "unlock": "the argument 'unlock'",
    "seed": "the argument 'seeds'",
}


def env_label(d: int, growth: str, transfer: bool) -> str:
    return f"d{d}-{growth}-{'tl' if transfer else 'notl'}"


def table1_specs(
    *,
    seeds: Sequence[int] = (0, 1, 2),
    episodes: int = 40_000,
    reward_bounds: Sequence[float] = REWARD_BOUNDS,
    unlock: str = "face",
    env_options: dict[str, Any] | None = None,
    teacher_options: dict[str, Any] | None = None,
) -> list[RunSpec]:
    """Every run of the table: 8 configurations x (random, ALP-GMM, SPALP per r_b) x seeds.

    The arguments are validated (:data:`TABLE1_SCHEMA`); ``env_options`` may not set what the
    configurations set (``dims``, ``cubes_per_dim``, ``growth``, ``transfer``), nor ``unlock`` or
    ``seed``: the labels would not show it.
    """
    args = check_table(
        {
            "seeds": seeds, "episodes": episodes, "reward_bounds": reward_bounds,
            "unlock": unlock, "env_options": env_options, "teacher_options": teacher_options,
        },
        TABLE1_SCHEMA, where="table1_specs",
    )  # fmt: skip
    schema = {k: v for k, v in TOY_ENV_SCHEMA.items() if k not in TABLE1_ENV_KEYS}
    extra_env = check_options(
        args["env_options"] or {}, schema, TABLE1_ENV_KEYS, where="table1_specs",
        section="env_options",
    )  # fmt: skip
    teachers = _teachers(args["teacher_options"] or {}, args["reward_bounds"])
    specs = []
    for d, n, growth, tl in TOY_CONFIGS:
        env = {"dims": d, "cubes_per_dim": n, "growth": growth, "transfer": tl,
               "unlock": args["unlock"], **extra_env}  # fmt: skip
        for (name, options), seed in itertools.product(teachers, args["seeds"]):
            specs.append(
                RunSpec(
                    kind="toy",
                    env=env,
                    teacher={"name": name, "options": dict(options)},
                    seed=seed,
                    episodes=args["episodes"],
                    labels={
                        "env": env_label(d, growth, tl),
                        "teacher": teacher_label(name, options),
                    },
                )
            )
    check_distinct(specs, "table1_specs", "reward bounds that differ in their first 6 digits")
    return specs


def _teachers(
    options: dict[str, Any], reward_bounds: Sequence[float]
) -> list[tuple[str, dict[str, Any]]]:
    """The table's teachers: random, ALP-GMM and SPALP at each bound, with their options."""
    for key in TOY_TEACHER_KEYS:
        if key in options:
            raise ValueError(
                f"table1_specs: [teacher_options] {key} conflicts with the table, which sets "
                f"it; allowed: the other options of the alp-gmm and spalp teachers"
            )
    spalp = [("spalp", {**options, "reward_bound": float(rb)}) for rb in reward_bounds]
    return [("random", {}), ("alp-gmm", dict(options)), *spalp]


def _stats(values: Sequence[float]) -> tuple[float, float, int]:
    v = np.asarray(values, dtype=float)
    se = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else math.nan
    return float(v.mean()), se, int(v.size)


def _welch(a: Sequence[float], b: Sequence[float]) -> str:
    from scipy.stats import ttest_ind

    if len(a) < 2 or len(b) < 2:
        return "n/a (n < 2)"
    if np.std(a) == 0 and np.std(b) == 0:
        return "n/a (no variance)" if np.mean(a) == np.mean(b) else "n/a (no variance, differ)"
    with quiet_precision_loss():  # nearly identical seeds (all near 100 %): an answer, not a fault
        res = ttest_ind(a, b, equal_var=False)
    return f"t = {res.statistic:+.2f}, p = {res.pvalue:.3f}"


def _fmt(mean: float, se: float) -> str:
    return f"{mean:.2f} ± {'n/a' if math.isnan(se) else f'{se:.2f}'}"


def table1_markdown(
    summaries: Sequence[dict[str, Any]],
    *,
    fixed_reward_bound: float = FIXED_REWARD_BOUND,
    command: str | None = None,
) -> str:
    """Our Table 1 beside the paper's, with Welch t-tests of SPALP against ALP-GMM."""
    by: dict[tuple[str, str], list[float]] = {}
    for s in summaries:
        key = (s["labels"]["env"], s["labels"]["teacher"])
        by.setdefault(key, []).append(float(s["final_mastered"]))
    seeds = sorted({int(s["seed"]) for s in summaries})
    episodes = sorted({int(s["episodes"]) for s in summaries})
    lines = ["# Table 1: % mastered hypercubes (toy environment)", ""]
    if command:
        lines += ["Produced by:", "", "```", command, "```", ""]
    paper_length = int(TABLE1_DEFAULTS["episodes"])
    if episodes and episodes != [paper_length]:
        lines += [
            f"**Note: these runs are {' / '.join(f'{e:,}' for e in episodes)} episodes long, the "
            f"paper's {paper_length:,}** (a `--quick` run, or `--episodes`): fewer episodes "
            "mean fewer cubes mastered, so the `ours` column is not comparable with `paper`.",
            "",
        ]
    lines += [
        f"Seeds: {seeds}; episodes per run: {episodes}. Mean ± standard error over seeds. "
        "`spalp (best r_b)` picks, per configuration, the r_b with the highest mean, as the paper "
        f"did (an optimistic, selected number); `spalp (r_b = {fixed_reward_bound:g})` uses one "
        "bound fixed in advance for all configurations (the honest number). Welch's t-test "
        "compares each SPALP row with ALP-GMM of the same configuration.",
        "",
        "| d | reward | TL | teacher | r_b | ours | paper | vs ALP-GMM (Welch) |",
        "|---|---|---|---|---:|---:|---:|---|",
    ]
    for d, _n, growth, tl in TOY_CONFIGS:
        env = env_label(d, growth, tl)
        paper = PAPER_TABLE1[(d, growth, tl)]
        tl_s = "yes" if tl else "no"
        alp = by.get((env, "alp-gmm"), [])
        for name in ("random", "alp-gmm"):
            vals = by.get((env, name), [])
            p_mean, p_se, _ = paper[name]
            ours = _fmt(*_stats(vals)[:2]) if vals else "missing"
            lines.append(
                f"| {d} | {growth} | {tl_s} | {name} | - | {ours} | {_fmt(p_mean, p_se)} | |"
            )
        spalp = {
            teacher: vals
            for (e, teacher), vals in by.items()
            if e == env and parse_teacher_label(teacher)[1] is not None
        }
        p_mean, p_se, p_rb = paper["spalp"]
        if spalp:
            best = max(spalp, key=lambda t: np.mean(spalp[t]))
            rb_best = f"{parse_teacher_label(best)[1]:g}"
            lines.append(
                f"| {d} | {growth} | {tl_s} | spalp (best r_b) | {rb_best} | "
                f"{_fmt(*_stats(spalp[best])[:2])} | {_fmt(p_mean, p_se)} (r_b {p_rb:g}) | "
                f"{_welch(spalp[best], alp)} |"
            )
            fixed = teacher_label("spalp", {"reward_bound": fixed_reward_bound})
            if fixed in spalp:
                lines.append(
                    f"| {d} | {growth} | {tl_s} | spalp (fixed r_b) | {fixed_reward_bound:g} | "
                    f"{_fmt(*_stats(spalp[fixed])[:2])} | | {_welch(spalp[fixed], alp)} |"
                )
        else:
            lines.append(
                f"| {d} | {growth} | {tl_s} | spalp | - | missing | {_fmt(p_mean, p_se)} | |"
            )
    lines.append("")
    lines += _all_bounds_table(by)
    return "\n".join(lines) + "\n"


def _all_bounds_table(by: dict[tuple[str, str], list[float]]) -> list[str]:
    bounds = sorted(
        {t for (_, t) in by if parse_teacher_label(t)[1] is not None},
        key=lambda t: -parse_teacher_label(t)[1],
    )
    if not bounds:
        return []
    head = " | ".join(f"{parse_teacher_label(b)[1]:g}" for b in bounds)
    lines = [
        "## SPALP for every r_b (mean over seeds)",
        "",
        f"| configuration | alp-gmm | {head} |",
        "|---|---:|" + "---:|" * len(bounds),
    ]
    for d, _n, growth, tl in TOY_CONFIGS:
        env = env_label(d, growth, tl)
        alp = by.get((env, "alp-gmm"))
        cells = [f"{np.mean(by[(env, b)]):.1f}" if (env, b) in by else "-" for b in bounds]
        alp_s = f"{np.mean(alp):.1f}" if alp else "-"
        lines.append(f"| {env} | {alp_s} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def write_table1(path: str | Path, summaries: Sequence[dict[str, Any]], **kwargs: Any) -> Path:
    return atomic_write_bytes(path, table1_markdown(summaries, **kwargs).encode("utf-8"))
