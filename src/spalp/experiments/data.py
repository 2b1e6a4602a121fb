"""Results as data: the finished runs of a sweep as two small CSV files, and back.

The run directories behind a results document are large (a replay buffer, every fit's mixture);
the numbers its tables show are not. :func:`write_data` keeps, for every finished run under a
folder, one row of ``<name>.csv``::

    run, split, kind, env, teacher, teacher_name, teacher_options, env_options, seed, budget,
    <metric>, <metric>, ...

(``run``: the run directory relative to the folder; ``split``: ``tuning`` / ``heldout`` / ``all``;
``env`` and ``teacher``: the labels tables group by; ``teacher_options`` / ``env_options``: the
spec's options as canonical JSON; ``budget``: episodes (toy) or env steps (RL); then every finite
number of the run's ``summary.json`` but its wall time), and the points of its curve in
``<name>_curves.csv`` (``run, split, x, metric, value``: the toy's % mastered every 1000 episodes).
Floats are written with ``repr``, so reading them back gives the same bits: tables regenerated
from the data equal those made from the run directories. :func:`read_data` reads a run table,
:func:`summaries` turns its rows back into the summaries the table functions take.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spalp._atomic import atomic_write_text
from spalp.records import CURVE, RunRecord, find_runs, read_csv, read_run

__all__ = [
    "RUN_COLUMNS",
    "SPLITS",
    "WALL_COLUMNS",
    "DataRecord",
    "curve_rows",
    "evaluation_rows",
    "merge_parts",
    "read_curve_points",
    "read_curves",
    "read_data",
    "read_wall_times",
    "records",
    "run_rows",
    "summaries",
    "sweep_rows",
    "wall_table",
    "write_data",
    "write_sweep_data",
    "write_wall_times",
]

#: The fixed columns of a run table, before its metrics.
RUN_COLUMNS = ("run", "split", "kind", "env", "teacher", "teacher_name", "teacher_options",
               "env_options", "seed", "budget")  # fmt: skip
#: What a run's ``split`` may be.
SPLITS = ("all", "tuning", "heldout")
#: Summary keys that are not metrics (already columns, or not reproducible: the wall time).
_NOT_METRICS = {"episodes", "seed", "kind", "teacher", "labels", "wall_seconds", "algo"}
_CURVE_COLUMNS = ("run", "split", "x", "metric", "value")
#: The columns of a wall-time table (:func:`write_wall_times`).
WALL_COLUMNS = ("run", "env", "teacher", "seed", "wall_seconds")


def _canonical(value: Any) -> str:
    return json.dumps(value if value is not None else {}, sort_keys=True, separators=(",", ":"))


def _metrics(summary: dict[str, Any]) -> dict[str, float]:
    out = {}
    for key, value in summary.items():
        if key in _NOT_METRICS or isinstance(value, bool) or not isinstance(value, int | float):
            continue
        if math.isfinite(value):
            out[key] = float(value)
    return out


def _finished(root: Path, split: str) -> Iterator[tuple[Path, RunRecord]]:
    """``(path, record)`` of every finished run below ``root``, each read once."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    for path in find_runs(root):
        record = read_run(path)
        if record.summary is not None:
            yield path, record


def _run_row(root: Path, path: Path, record: RunRecord, split: str) -> dict[str, Any]:
    teacher = record.spec.get("teacher") if isinstance(record.spec, dict) else None
    options = teacher.get("options", {}) if isinstance(teacher, dict) else {}
    env = record.spec.get("env") if isinstance(record.spec, dict) else None
    return {
        "run": path.relative_to(root).as_posix(), "split": split, "kind": record.kind,
        "env": record.env, "teacher": record.teacher, "teacher_name": record.teacher_name,
        "teacher_options": _canonical(options), "env_options": _canonical(env),
        "seed": record.seed, "budget": record.length, **_metrics(record.summary),
    }  # fmt: skip


def _curve_points(root: Path, path: Path, split: str) -> list[dict[str, Any]]:
    if not (path / CURVE).is_file():
        return []
    curve = read_csv(path / CURVE, required=("episode", "mastered"))
    run = path.relative_to(root).as_posix()
    return [{"run": run, "split": split, "x": int(x), "metric": "mastered", "value": float(v)}
            for x, v in zip(curve["episode"], curve["mastered"], strict=True)]  # fmt: skip


def sweep_rows(
    root: str | os.PathLike[str], split: str = "all"
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``(run rows, curve points)`` of the finished runs below ``root``, reading each run once."""
    root = Path(root)
    runs, curves = [], []
    for path, record in _finished(root, split):
        runs.append(_run_row(root, path, record, split))
        curves += _curve_points(root, path, split)
    return runs, curves


def run_rows(root: str | os.PathLike[str], split: str = "all") -> list[dict[str, Any]]:
    """One row per finished run below ``root`` (see the module docstring), sorted by ``run``."""
    root = Path(root)
    return [_run_row(root, path, record, split) for path, record in _finished(root, split)]


def curve_rows(root: str | os.PathLike[str], split: str = "all") -> list[dict[str, Any]]:
    """The curve points of every finished run below ``root`` (toy runs: ``curve.csv``)."""
    root = Path(root)
    return [p for path, _ in _finished(root, split) for p in _curve_points(root, path, split)]


def write_sweep_data(
    data_dir: str | os.PathLike[str],
    name: str,
    sweeps: Iterable[tuple[str, Path]],
    curve_splits: Sequence[str] | None = None,
) -> list[Path]:
    """:func:`write_data` of the finished runs of sweep folders, given as ``(split, folder)``
    pairs (each folder holding ``runs/``): how a command leaves its results as data.
    ``curve_splits``: keep the curve points of these splits only (default: every split's)."""
    runs, curves = [], []
    for split, sweep in sweeps:
        more_runs, more_curves = sweep_rows(_runs_dir(sweep), split)
        runs += more_runs
        curves += more_curves if curve_splits is None or split in curve_splits else []
    return write_data(data_dir, name, runs, curves)


def write_wall_times(data_dir: str | os.PathLike[str], name: str, sweeps: Iterable[Path]) -> Path:
    """``<data_dir>/<name>_wall.csv``: the wall time of every finished run of sweep folders
    (columns :data:`WALL_COLUMNS`, ``run`` relative to its folder's ``runs/``, sorted by ``env``
    and ``run``). Kept apart from the run table: a measurement of one machine, not a result a
    rerun reproduces; a run without a finite ``wall_seconds`` is left out."""
    _check_name(name)
    rows = []
    for sweep in sweeps:
        root = _runs_dir(sweep)
        for path, record in _finished(root, "all"):
            wall = record.summary.get("wall_seconds")
            if isinstance(wall, int | float) and not isinstance(wall, bool) and math.isfinite(wall):
                rows.append({"run": path.relative_to(root).as_posix(), "env": record.env,
                             "teacher": record.teacher, "seed": record.seed,
                             "wall_seconds": float(wall)})  # fmt: skip
    return _write_wall(Path(data_dir), name, rows)


def _write_wall(data_dir: Path, name: str, rows: list[dict[str, Any]]) -> Path:
    rows = sorted(rows, key=lambda r: (r["env"], r["run"]))
    return atomic_write_text(data_dir / f"{name}_wall.csv", _csv_text(WALL_COLUMNS, rows))


def read_wall_times(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a wall-time table (:func:`write_wall_times`); ``ValueError`` naming the file
    and line when it is not one."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != WALL_COLUMNS:
            raise ValueError(f"{path} is not a wall-time table: its header must be {WALL_COLUMNS}")
        rows = []
        for line, raw in enumerate(reader, start=2):
            try:
                wall = float(raw["wall_seconds"])
                if not math.isfinite(wall) or wall < 0:
                    raise ValueError(f"wall_seconds must be a finite number >= 0, got {wall}")
                rows.append({**raw, "seed": int(raw["seed"]), "wall_seconds": wall})
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{path} line {line}: {exc}") from None
    return rows


def wall_table(
    rows: Sequence[dict[str, Any]], order: Sequence[str] = (), per: tuple[int, str] | None = None
) -> str:
    """The wall times of :func:`read_wall_times` rows per teacher (Markdown): runs, median and
    range of seconds per run, the total in hours; teachers in ``order``, then the others sorted.
    ``per=(n, unit)`` adds the median's milliseconds per ``unit``, for runs of ``n`` units."""
    by: dict[str, list[float]] = {}
    for row in rows:
        by.setdefault(row["teacher"], []).append(row["wall_seconds"])
    teachers = [t for t in order if t in by] + sorted(set(by) - set(order))
    head = "| teacher | runs | median s / run | range s |"
    head += f" ms / {per[1]} (median) |" if per else ""
    lines = [head + " total h |", "|---|---:|---:|---|" + ("---:|" if per else "") + "---:|"]
    for teacher in teachers:
        w = np.array(by[teacher])
        median = float(np.median(w))
        cells = [teacher, str(w.size), f"{median:.1f}", f"{w.min():.1f}-{w.max():.1f}"]
        cells += [f"{1000 * median / per[0]:.3f}"] if per else []
        lines.append("| " + " | ".join([*cells, f"{w.sum() / 3600:.2f}"]) + " |")
    total = sum(sum(v) for v in by.values()) / 3600
    lines += ["", f"All {sum(map(len, by.values()))} runs: {total:.2f} h of wall time."]
    return "\n".join(lines) + "\n"


def _runs_dir(sweep: str | os.PathLike[str]) -> Path:
    """A sweep folder's ``runs/``; ``ValueError`` when it has none."""
    root = Path(sweep) / "runs"
    if not root.is_dir():
        raise ValueError(f"{sweep} is not a sweep folder (no runs/ in it)")
    return root


def _check_name(name: str) -> None:
    if not name or not all(c.isalnum() or c in "-_" for c in name):
        raise ValueError(f"data name must be letters, digits, '-' or '_', got {name!r}")


def _cell(value: Any) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def _csv_text(header: Sequence[str], rows: Iterable[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([_cell(row[h]) if h in row else "" for h in header])
    return buf.getvalue()


def write_data(
    data_dir: str | os.PathLike[str],
    name: str,
    runs: Sequence[dict[str, Any]],
    curves: Sequence[dict[str, Any]] = (),
) -> list[Path]:
    """Write ``<data_dir>/<name>.csv`` (and ``<name>_curves.csv`` when there are curve points).

    Rows are sorted by ``(split, run)`` so that the files do not depend on the order the runs
    finished in; metric columns are the sorted union of the rows' metrics.
    """
    _check_name(name)
    data_dir = Path(data_dir)
    metrics = sorted({k for r in runs for k in r} - set(RUN_COLUMNS))
    ordered = sorted(runs, key=lambda r: (r["split"], r["run"]))
    written = [atomic_write_text(data_dir / f"{name}.csv",
                                 _csv_text([*RUN_COLUMNS, *metrics], ordered))]  # fmt: skip
    if curves:
        points = sorted(curves, key=lambda r: (r["split"], r["run"], r["metric"], r["x"]))
        written.append(atomic_write_text(data_dir / f"{name}_curves.csv",
                                         _csv_text(_CURVE_COLUMNS, points)))  # fmt: skip
    return written


def read_data(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a run table written by :func:`write_data` (metrics as floats, seed and budget
    as ints); ``ValueError`` naming the file when it is not one."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        missing = [c for c in RUN_COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"{path} is not a run table: it lacks {', '.join(missing)}")
        rows = []
        for line, raw in enumerate(reader, start=2):
            try:
                row = {k: raw[k] for k in RUN_COLUMNS}
                row["seed"], row["budget"] = int(raw["seed"]), int(raw["budget"])
                row.update({k: float(v) for k, v in raw.items() if k not in RUN_COLUMNS and v})
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{path} line {line}: {exc}") from None
            rows.append(row)
    return rows


def summaries(rows: Iterable[dict[str, Any]], split: str | None = None) -> list[dict[str, Any]]:
    """``summary.json``-like dicts of run-table rows (of one ``split`` if given), as
    :func:`spalp.experiments.sweep.run_sweep` returns them: labels, seed, episodes, metrics."""
    out = []
    for row in rows:
        if split is not None and row["split"] != split:
            continue
        metrics = {k: v for k, v in row.items() if k not in RUN_COLUMNS}
        out.append({
            **metrics, "kind": row["kind"], "teacher": row["teacher_name"], "seed": row["seed"],
            "episodes": row["budget"], "labels": {"env": row["env"], "teacher": row["teacher"]},
        })  # fmt: skip
    return out


Curves = dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]


def read_curves(path: str | os.PathLike[str], metric: str | None = None) -> Curves:
    """``{(split, run): (x, value)}`` of a curves file written by :func:`write_data` (one metric,
    ``mastered``, per toy run; ``metric``: keep that metric's points only, for files with several;
    ``ValueError`` naming the file when it is not one)."""
    path = Path(path)
    points: dict[tuple[str, str], list[tuple[float, float]]] = {}
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if list(reader.fieldnames or []) != list(_CURVE_COLUMNS):
            raise ValueError(f"{path} is not a curves file: its header must be {_CURVE_COLUMNS}")
        for line, raw in enumerate(reader, start=2):
            if metric is not None and raw["metric"] != metric:
                continue
            try:
                point = (float(raw["x"]), float(raw["value"]))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{path} line {line}: {exc}") from None
            points.setdefault((raw["split"], raw["run"]), []).append(point)
    return {k: (np.array([x for x, _ in v]), np.array([y for _, y in v]))
            for k, v in points.items()}  # fmt: skip


def read_curve_points(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The points of a curves file written by :func:`write_data` as the rows it was written
    from (``x`` an int, ``value`` a float); ``ValueError`` naming the file and line."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if list(reader.fieldnames or []) != list(_CURVE_COLUMNS):
            raise ValueError(f"{path} is not a curves file: its header must be {_CURVE_COLUMNS}")
        points = []
        for line, raw in enumerate(reader, start=2):
            try:
                points.append({**raw, "x": int(raw["x"]), "value": float(raw["value"])})
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{path} line {line}: {exc}") from None
    return points


def _part_files(part: Path) -> tuple[Path, Path, Path]:
    return (part.with_name(f"{part.name}.csv"), part.with_name(f"{part.name}_curves.csv"),
            part.with_name(f"{part.name}_wall.csv"))  # fmt: skip


def merge_parts(
    data_dir: str | os.PathLike[str], name: str, parts: Sequence[str | os.PathLike[str]]
) -> list[Path]:
    """``<data_dir>/<name>.csv``, its curves and its wall times from *parts*: data written a
    piece at a time (``<part>.csv``, ``<part>_curves.csv`` and ``<part>_wall.csv`` of
    :func:`write_sweep_data` and :func:`write_wall_times`, e.g. one per sweep folder, kept
    when the folders could not be). The files equal those one collection of every folder
    would write. ``ValueError`` when a run is in two parts or a part lacks a file."""
    runs: list[dict[str, Any]] = []
    curves: list[dict[str, Any]] = []
    walls: list[dict[str, Any]] = []
    seen: dict[tuple[str, str], Path] = {}
    for part in map(Path, parts):
        table, curve_file, wall_file = _part_files(part)
        for row in read_data(table):
            key = (row["split"], row["run"])
            if key in seen:
                raise ValueError(f"run {row['run']} ({row['split']}) is in both {seen[key]} "
                                 f"and {table}")  # fmt: skip
            seen[key] = table
            runs.append(row)
        curves += read_curve_points(curve_file) if curve_file.is_file() else []
        walls += read_wall_times(wall_file)
    written = write_data(data_dir, name, runs, curves)
    return [*written, _write_wall(Path(data_dir), name, walls)]


class DataRecord(RunRecord):
    """A run known from the data only: a :class:`~spalp.records.RunRecord` whose curve comes
    from the curves file, so that the figures of :mod:`spalp.plots` draw it as a run directory."""

    points: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0))

    def curve(self) -> tuple[np.ndarray, np.ndarray, str]:
        return self.points[0], self.points[1], "episodes"


def records(
    rows: Iterable[dict[str, Any]],
    curves: Curves,
    split: str | None = None,
) -> list[DataRecord]:
    """One :class:`DataRecord` per run-table row (of one ``split`` if given), with its curve."""
    out = []
    for row in rows:
        if split is not None and row["split"] != split:
            continue
        record = DataRecord(
            path=Path(row["run"]), source="data", kind=row["kind"], env=row["env"],
            teacher=row["teacher"], teacher_name=row["teacher_name"], seed=row["seed"],
            length=row["budget"], spec={}, summary=summaries([row])[0],
        )  # fmt: skip
        record.points = curves.get((row["split"], row["run"]), (np.zeros(0), np.zeros(0)))
        out.append(record)
    return out


def evaluation_rows(
    folder: str | os.PathLike[str], kind: str, root: str | os.PathLike[str] | None = None
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``(run rows, curve points)`` of RL runs kept only as their ``evaluation.csv`` files.

    ``folder`` holds one ``<teacher>-s<seed>.csv`` per run (a copy of the run's
    ``evaluation.csv``, as docs/results/walker/csv/ does). Each run's row has its final value of
    every column (``final_<column>``; for per-task return columns ``return_NN`` their mean,
    ``final_mean_return``) and its curve points every evaluation, ``x`` the env step. ``run`` is
    the file's path relative to ``root`` (default: ``folder``), without ``.csv``.
    """
    folder = Path(folder)
    base = folder if root is None else Path(root)
    runs, curves = [], []
    for path in sorted(folder.glob("*.csv")):
        teacher, sep, seed = path.stem.rpartition("-s")
        if not sep or not seed.isdigit():
            raise ValueError(f"{path}: expected a <teacher>-s<seed>.csv file name")
        cols = read_csv(path, ("step",))
        per_task = [c for c in cols if c.startswith("return_") and c[7:].isdigit()]
        if per_task:
            cols = {k: v for k, v in cols.items() if k not in per_task}
            cols["mean_return"] = np.mean([read_csv(path)[c] for c in per_task], axis=0)
        run = path.relative_to(base).with_suffix("").as_posix()
        metrics = {f"final_{k}": float(v[-1]) for k, v in cols.items() if k != "step"}
        runs.append({"run": run, "split": "all", "kind": kind, "env": kind, "teacher": teacher,
                     "teacher_name": teacher.split("-rb")[0], "teacher_options": "{}",
                     "env_options": "{}", "seed": int(seed), "budget": int(cols["step"][-1]),
                     **metrics})  # fmt: skip
        curves += [{"run": run, "split": "all", "x": int(x), "metric": k, "value": float(y)}
                   for k, v in cols.items() if k != "step"
                   for x, y in zip(cols["step"], v, strict=True)]  # fmt: skip
    if not runs:
        raise ValueError(f"no <teacher>-s<seed>.csv evaluation file in {folder}")
    return runs, curves
