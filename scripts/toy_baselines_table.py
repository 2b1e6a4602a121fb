"""The toy Table 1 rows of RIAC and Covar-GMM beside Table 1's random and ALP-GMM (#15).

    bash docs/results/configs/toy_baselines.sh 2     # the 48 runs into runs/toy-baselines/
    python scripts/toy_baselines_table.py            # prints the Markdown table

Reads each run's ``summary.json`` through ``spalp.records`` (3 seeds per row and teacher) and the
random / ALP-GMM rows of ``docs/results/table1.md`` (mean and SE over the same seeds 0-2); Welch's
test from those summary statistics, Holm's correction over the rows that have variance.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
from scipy import stats

from spalp.experiments.stats import holm
from spalp.records import find_runs, read_run

ROWS = [f"d{d}-{g}-{tl}" for d in (2, 3) for g in ("linear", "sigmoid") for tl in ("notl", "tl")]
TABLE1_ROW = re.compile(
    r"\| (\d) \| (\w+) \| (no|yes) \| (random|alp-gmm) \| - \| ([\d.]+) ± ([\d.]+) \|"
)


def table1_rows(path: Path) -> dict[tuple[str, str], tuple[float, float]]:
    """``{(row, teacher): (mean, SE)}`` of Table 1's random and ALP-GMM rows."""
    out = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        m = TABLE1_ROW.match(line)
        if m:
            d, growth, tl, teacher, mean, se = m.groups()
            row = f"d{d}-{growth}-{'tl' if tl == 'yes' else 'notl'}"
            out[(row, teacher)] = (float(mean), float(se))
    return out


def ours(root: Path) -> dict[tuple[str, str], np.ndarray]:
    """``{(row, teacher): final % mastered per seed}`` of the finished runs under ``root``."""
    values: dict[tuple[str, str], list[float]] = {}
    for path in find_runs(root):
        r = read_run(path)
        if r.summary is not None:
            values.setdefault((r.env, r.teacher), []).append(float(r.summary["final_mastered"]))
    return {k: np.array(v) for k, v in values.items()}


def welch(a: np.ndarray, mean_b: float, se_b: float, n_b: int = 3) -> float:
    """Welch's p of ``a`` against a group known by its mean and SE (NaN without variance)."""
    se_a = float(stats.sem(a))
    if se_a == 0 and se_b == 0:
        return float("nan")
    sd_a, sd_b = se_a * np.sqrt(len(a)), se_b * np.sqrt(n_b)
    test = stats.ttest_ind_from_stats(a.mean(), sd_a, len(a), mean_b, sd_b, n_b, equal_var=False)
    return float(test.pvalue)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, default=Path("runs/toy-baselines"))
    parser.add_argument("--table1", type=Path, default=Path("docs/results/table1.md"))
    args = parser.parse_args()
    ref, values = table1_rows(args.table1), ours(args.runs)
    cells = [(row, t, values[(row, t)]) for row in ROWS for t in ("riac", "covar-gmm")]
    p = [welch(v, *ref[(row, "alp-gmm")]) for row, _, v in cells]
    finite = [i for i, x in enumerate(p) if np.isfinite(x)]
    corrected = dict(zip(finite, holm([p[i] for i in finite]), strict=True))
    print("| row | teacher | ours (mean ± SE) | random (Table 1) | ALP-GMM (Table 1) | "
          "vs ALP-GMM | Welch p | p (Holm) |")  # fmt: skip
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for i, (row, teacher, v) in enumerate(cells):
        (rm, rse), (am, ase) = ref[(row, "random")], ref[(row, "alp-gmm")]
        pw = f"{p[i]:.3g} | {corrected[i]:.3g}" if i in corrected else "n/a (no variance) |"
        print(f"| {row} | {teacher} | {v.mean():.2f} ± {stats.sem(v):.2f} (n={len(v)}) | "
              f"{rm:.2f} ± {rse:.2f} | {am:.2f} ± {ase:.2f} | {v.mean() - am:+.2f} | {pw} |")


if __name__ == "__main__":
    main()
