"""The runs of a sweep as a pandas DataFrame, aggregated over seeds (``spalp results``).

Needs the ``results`` extra (pandas), imported when a function here is called.

:func:`load_results` reads every run directory below a sweep directory (any directory holding a
``config.json`` of a :class:`~spalp.experiments.runs.RunSpec`): one row per run with

- ``run``: the run directory relative to the sweep directory;
- ``status``: ``"ok"`` (``summary.json``), ``"failed"`` (``failed.json``), ``"unfinished"``, or
  ``"damaged"`` (its ``config.json`` or ``summary.json`` cannot be read; ``error`` says why);
- ``kind``, ``env`` and ``teacher`` (the labels), ``teacher_name``, ``seed``, ``length``;
- the config columns ``env.<option>`` and ``teacher.<option>`` (one per option used anywhere);
- the final metrics of the summary (``final_mastered``, ``wall_seconds``, ...; NaN where absent).

:func:`aggregate_results` groups the finished runs by configuration columns and gives, per metric,
``<metric>_mean``, ``<metric>_se`` (standard error of the mean over seeds, ``std(ddof=1)/sqrt(n)``;
NaN for one run) and ``n``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from spalp.records import FAILED, SUMMARY, read_json

__all__ = [
    "DEFAULT_BY",
    "aggregate_results",
    "damaged_runs",
    "format_table",
    "load_results",
    "metric_columns",
]

#: Default grouping of :func:`aggregate_results`: one row per configuration.
DEFAULT_BY = ("kind", "env", "teacher")
#: Summary keys that are bookkeeping, not metrics.
_NOT_METRICS = {"episodes", "seed", "kind", "teacher", "labels"}


def _pandas():
    try:
        import pandas as pd
    except ImportError as exc:
        raise ValueError(
            f"results tables need pandas: pip install 'spalp-rl[results]' ({exc})"
        ) from exc
    return pd


def _cell(value: Any) -> Any:
    # Lists and tables do not fit a cell: keep them as JSON text.
    if isinstance(value, dict | list | tuple):
        return json.dumps(value, sort_keys=True)
    return value


def load_results(sweep_dir: str | Path):
    """One row per run directory below ``sweep_dir`` (see the module docstring); a DataFrame.

    A run directory whose ``config.json`` or ``summary.json`` cannot be read is not dropped: it
    gets ``status`` ``"damaged"`` and an ``error`` naming the file and what is wrong with it.
    Raises ``ValueError`` when ``sweep_dir`` is not a directory or holds no run.
    """
    pd = _pandas()
    root = Path(sweep_dir)
    if not root.is_dir():
        raise ValueError(f"{root} is not a directory")
    rows = [row for config in sorted(root.rglob("config.json")) if (row := _run_row(root, config))]
    if not rows:
        raise ValueError(f"no run directories (config.json of a run) under {root}")
    return pd.DataFrame(rows)


def _run_row(root: Path, config: Path) -> dict[str, Any] | None:
    """The row of the run whose spec is ``config``; ``None`` for a config.json of no run."""
    run_dir = config.parent
    has_outcome = (run_dir / SUMMARY).is_file() or (run_dir / FAILED).is_file()
    rel = run_dir.relative_to(root).as_posix()
    try:
        row = _spec_columns(read_json(config))
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        if not has_outcome:
            return None  # some other config.json (e.g. inside an RL training dir)
        return {"run": rel, "status": "damaged", "error": f"{config}: {_reason(exc)}"}
    row = {"run": rel, "status": "unfinished", **row}
    if (run_dir / SUMMARY).is_file():
        try:
            row.update(_summary_columns(read_json(run_dir / SUMMARY)), status="ok")
        except (ValueError, TypeError, AttributeError) as exc:
            row.update(status="damaged", error=f"{run_dir / SUMMARY}: {_reason(exc)}")
    elif (run_dir / FAILED).is_file():
        row["status"] = "failed"
        try:
            row["error"] = str(read_json(run_dir / FAILED).get("error", ""))
        except (ValueError, AttributeError):
            row["error"] = f"unreadable {run_dir / FAILED}"
    return row


def _reason(exc: Exception) -> str:
    return str(exc) if isinstance(exc, ValueError) else f"malformed ({exc!r})"


def _spec_columns(spec: Any) -> dict[str, Any]:
    """The config columns of a stored run spec; raises on anything that is not one."""
    if not isinstance(spec, dict) or not {"kind", "teacher", "seed"} <= set(spec):
        raise ValueError("not the config.json of a run (needs kind, teacher and seed)")
    labels, teacher = spec.get("labels", {}), spec["teacher"]
    row: dict[str, Any] = {
        "kind": str(spec["kind"]),
        "env": str(labels.get("env", "")),
        "teacher": str(labels.get("teacher", teacher.get("name", ""))),
        "teacher_name": str(teacher.get("name", "")),
        "seed": _int(spec["seed"], "seed"),
        "length": _int(spec.get("episodes", 0), "episodes"),
    }
    row.update({f"env.{k}": _cell(v) for k, v in spec.get("env", {}).items()})
    row.update({f"teacher.{k}": _cell(v) for k, v in teacher.get("options", {}).items()})
    return row


def _int(value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{key} must be an integer, got {value!r}")
    return value


def _summary_columns(summary: Any) -> dict[str, Any]:
    """The metric columns of a ``summary.json``: numbers as floats, the rest as cells."""
    if not isinstance(summary, dict):
        raise ValueError(f"a summary must be a JSON object, got {type(summary).__name__}")
    numeric = (int, float, str)
    return {
        key: float(value) if isinstance(value, numeric) and _is_num(value) else _cell(value)
        for key, value in summary.items()
        if key not in _NOT_METRICS
    }


def _is_num(value: Any) -> bool:
    if isinstance(value, bool):
        return False
    try:
        float(value)
    except (TypeError, ValueError):
        return False
    return True


def metric_columns(df) -> list[str]:
    """The numeric metric columns of a :func:`load_results` frame (``wall_seconds`` last)."""
    config = {"run", "status", "kind", "env", "teacher", "teacher_name", "seed", "length", "error"}
    cols = [
        c
        for c in df.columns
        if c not in config
        and not c.startswith(("env.", "teacher."))
        and df[c].dtype.kind in "fiu"
    ]
    return sorted(cols, key=lambda c: c == "wall_seconds")


def aggregate_results(
    df,
    by: Sequence[str] = DEFAULT_BY,
    metrics: Sequence[str] | None = None,
):
    """Mean, standard error and count of ``metrics`` over the finished runs, grouped by ``by``.

    Parameters
    ----------
    df: a :func:`load_results` frame.
    by: grouping columns (default ``kind, env, teacher``: one row per configuration, seeds
        pooled). Any config column works, e.g. ``["env.growth", "teacher.reward_bound"]``.
    metrics: metric columns (default: every numeric metric but ``wall_seconds`` first, then it).

    Returns a DataFrame with the ``by`` columns, ``n``, ``failed`` (failed runs of the group),
    then ``<metric>_mean`` and ``<metric>_se`` per metric. Damaged runs (``status`` ``"damaged"``)
    are in no group; :func:`damaged_runs` lists them.
    """
    pd = _pandas()
    by = list(by)
    missing = [c for c in by if c not in df.columns]
    if missing:
        raise ValueError(
            f"unknown column(s) {', '.join(missing)} for --by; columns: {', '.join(df.columns)}"
        )
    if metrics is None:
        metrics = metric_columns(df)
    metrics = list(metrics)
    bad = [m for m in metrics if m not in df.columns]
    if bad:
        raise ValueError(
            f"unknown metric(s) {', '.join(bad)}; metrics: {', '.join(metric_columns(df))}"
        )
    keyed = df[df["status"] != "damaged"].copy()  # reported apart: their keys may be unknown
    for c in by:  # NaN keys (an option some runs do not set) would drop rows in groupby
        keyed[c] = keyed[c].astype(object).where(keyed[c].notna(), "")
    ok = keyed[keyed["status"] == "ok"]
    try:
        groups = list(keyed.groupby(by, sort=True, dropna=False))
    except TypeError:  # keys of mixed types that do not order: keep the order of appearance
        groups = list(keyed.groupby(by, sort=False, dropna=False))
    rows = []
    for key, group in groups:
        key = key if isinstance(key, tuple) else (key,)
        done = ok.loc[ok.index.intersection(group.index)]
        row: dict[str, Any] = dict(zip(by, key, strict=True))
        row["n"] = len(done)
        row["failed"] = int((group["status"] == "failed").sum())
        for m in metrics:
            values = pd.to_numeric(done[m], errors="coerce").dropna()
            n = len(values)
            row[f"{m}_mean"] = float(values.mean()) if n else math.nan
            row[f"{m}_se"] = float(values.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def damaged_runs(df) -> list[str]:
    """``"<run>: <error>"`` of every run of a :func:`load_results` frame that cannot be read."""
    if "error" not in df.columns:
        return []
    bad = df[df["status"] == "damaged"]
    return [f"{run}: {error}" for run, error in zip(bad["run"], bad["error"], strict=True)]


def format_table(agg, metrics: Sequence[str], by: Sequence[str]) -> str:
    """A Markdown table of an :func:`aggregate_results` frame: ``mean ± SE`` per metric."""
    head = [*by, *[f"{m} (mean ± SE)" for m in metrics], "n", "failed"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(by) + "---:|" * (len(metrics) + 2)]
    for _, r in agg.iterrows():
        cells = [str(r[c]) for c in by]
        for m in metrics:
            mean, se = r[f"{m}_mean"], r[f"{m}_se"]
            se_text = "n/a" if math.isnan(se) else f"{se:.2f}"
            cells.append("n/a" if math.isnan(mean) else f"{mean:.2f} ± {se_text}")
        cells += [str(int(r["n"])), str(int(r["failed"]))]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
