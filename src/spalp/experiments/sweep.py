"""Sweeps: grids of runs executed by a local process pool, resumable, with an aggregated table.

A sweep directory holds ``sweep.json`` (the list of run specs) and one run directory per run under
``runs/``. Running a sweep again does only the runs without a ``summary.json``.
"""

from __future__ import annotations

import math
import os
import sys
from collections import defaultdict
from collections.abc import Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spalp.experiments.io import read_json, write_json
from spalp.experiments.runs import SUMMARY, RunSpec, execute_run, is_complete

__all__ = [
    "SweepResult",
    "aggregate",
    "load_summaries",
    "markdown_table",
    "run_sweep",
    "teacher_label",
]


def teacher_label(name: str, options: dict[str, Any]) -> str:
    """Short label of a teacher config, e.g. ``spalp(rb=-0.4)``."""
    if name == "spalp" and "reward_bound" in options:
        return f"spalp(rb={float(options['reward_bound']):g})"
    return name


@dataclass
class SweepResult:
    specs: list[RunSpec]
    summaries: list[dict[str, Any]]
    failures: list[tuple[RunSpec, str]]
    skipped: int

    @property
    def ok(self) -> bool:
        return not self.failures


def _worker(spec_dict: dict[str, Any], run_dir: str) -> dict[str, Any]:
    # Importing the kinds registers them in the (possibly fresh) worker process.
    import spalp.experiments.toy  # noqa: F401

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    return execute_run(RunSpec.from_dict(spec_dict), run_dir)


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def run_sweep(
    specs: Sequence[RunSpec],
    out: str | Path,
    *,
    jobs: int | None = None,
    progress: bool = True,
) -> SweepResult:
    """Execute every run of ``specs`` not yet complete under ``out/runs``; gather all summaries."""
    out = Path(out)
    specs = list(specs)
    paths = [spec.relpath for spec in specs]
    dupes = {p for p in paths if paths.count(p) > 1}
    if dupes:
        raise ValueError(f"sweep has runs with the same labels and seed: {sorted(map(str, dupes))}")
    out.mkdir(parents=True, exist_ok=True)
    # sweep.json lists every run ever asked for in this directory (re-runs may extend a sweep).
    sweep_file = out / "sweep.json"
    listing = {str(p): s.to_dict() for s, p in zip(specs, paths, strict=True)}
    if sweep_file.exists():
        old = read_json(sweep_file).get("runs", {})
        listing = {**old, **listing} if isinstance(old, dict) else listing
    write_json(sweep_file, {"runs": listing})

    todo = [(s, out / "runs" / p) for s, p in zip(specs, paths, strict=True)]
    pending = [(s, d) for s, d in todo if not is_complete(d)]
    skipped = len(todo) - len(pending)
    failures: list[tuple[RunSpec, str]] = []
    jobs = default_jobs() if jobs is None else max(1, int(jobs))
    bar = _bar(len(todo), skipped, progress)
    if pending:
        if jobs == 1:
            for spec, run_dir in pending:
                try:
                    execute_run(spec, run_dir)
                except Exception as exc:
                    failures.append((spec, repr(exc)))
                _tick(bar)
        else:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                futures = {
                    pool.submit(_worker, spec.to_dict(), str(run_dir)): spec
                    for spec, run_dir in pending
                }
                remaining = set(futures)
                while remaining:
                    done, remaining = wait(remaining, return_when=FIRST_COMPLETED)
                    for fut in done:
                        exc = fut.exception()
                        if exc is not None:
                            failures.append((futures[fut], repr(exc)))
                        _tick(bar)
    if bar is not None:
        bar.close()
    summaries = [read_json(d / SUMMARY) for _, d in todo if is_complete(d)]
    return SweepResult(specs=specs, summaries=summaries, failures=failures, skipped=skipped)


def _bar(total: int, initial: int, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=initial, desc="runs", unit="run", file=sys.stderr)


def _tick(bar) -> None:
    if bar is not None:
        bar.update(1)


def load_summaries(sweep_dir: str | Path) -> list[dict[str, Any]]:
    """Every ``summary.json`` below ``sweep_dir`` (recursively)."""
    return [read_json(p) for p in sorted(Path(sweep_dir).rglob(SUMMARY))]


def aggregate(
    summaries: Iterable[dict[str, Any]], metric: str = "final_mastered"
) -> list[dict[str, Any]]:
    """Mean +- standard error of ``metric`` over seeds, per (env label, teacher label)."""
    groups: dict[tuple[str, str], list[float]] = defaultdict(list)
    for s in summaries:
        labels = s.get("labels", {})
        groups[(labels.get("env", ""), labels.get("teacher", s.get("teacher", "")))].append(
            float(s[metric])
        )
    rows = []
    for (env, teacher), values in groups.items():
        v = np.asarray(values)
        se = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else math.nan
        rows.append(
            {"env": env, "teacher": teacher, "mean": float(v.mean()), "se": se, "n": int(v.size)}
        )
    return rows


def markdown_table(rows: Sequence[dict[str, Any]], metric_name: str = "% mastered") -> str:
    lines = [f"| env | teacher | {metric_name} (mean ± SE) | n |", "|---|---|---:|---:|"]
    for r in rows:
        se = "n/a" if math.isnan(r["se"]) else f"{r['se']:.2f}"
        lines.append(f"| {r['env']} | {r['teacher']} | {r['mean']:.2f} ± {se} | {r['n']} |")
    return "\n".join(lines) + "\n"
