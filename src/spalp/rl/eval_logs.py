"""The evaluation CSV files: one row per evaluation, rewritten atomically.

:class:`EvaluationLog` (the mastery metric, the walker): ``step, percent_mastered, return_00,
return_01, ...`` (each test task's return, in test-set order). :class:`RateLog` (the success
metric, ball catching): ``step, catch_rate_target, catch_rate_uniform, mean_return_target,
mean_return_uniform`` (rates in percent, 0-100). Each file is rewritten through a temporary file
and ``os.replace`` so that a killed run never leaves a half-written row. ``summary(row)`` says a
row in words, as the result it was written from says itself (:mod:`spalp.rl.metrics`).
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

from spalp._atomic import atomic_write_text
from spalp.rl.metrics import (
    EvaluationResult,
    SuccessEvaluation,
    mastery_text,
    rate_label,
    rate_text,
    return_text,
)

__all__ = ["EvaluationLog", "RateLog"]

Row = dict[str, float]


class _CsvLog:
    """A CSV of evaluation rows with fixed ``columns`` (``step`` first), rewritten atomically."""

    columns: list[str]
    path: Path

    def _layout(self) -> str:
        return f"{len(self.columns)} columns"

    def rows(self) -> list[Row]:
        """All rows, as ``{column: value}`` (``step`` an int)."""
        if not self.path.exists():
            return []
        with self.path.open(newline="", encoding="utf-8") as f:
            try:
                reader = csv.DictReader(f)
                if reader.fieldnames is None:
                    raise ValueError(f"{self.path} is empty (no header row); the file is damaged")
                if reader.fieldnames != self.columns:
                    raise ValueError(
                        f"{self.path} has columns {reader.fieldnames}, expected {self._layout()}"
                    )
                return [self._parse(row, reader.line_num) for row in reader]
            except (UnicodeDecodeError, csv.Error) as exc:
                raise ValueError(f"{self.path} is not a CSV text file ({exc})") from None

    def _parse(self, row: dict[str | None, str | list[str] | None], line: int) -> Row:
        """One CSV row as numbers (``ValueError`` naming the file and line when it is damaged)."""
        if None in row or any(v is None for v in row.values()):
            raise ValueError(
                f"{self.path} line {line}: the row does not have the header's "
                f"{len(self.columns)} fields; the file is damaged"
            )
        parsed: Row = {}
        for key, value in row.items():
            try:
                parsed[str(key)] = float(value)  # type: ignore[arg-type]
            except ValueError:
                raise ValueError(
                    f"{self.path} line {line}: {key} = {value!r} is not a number; the file is "
                    "damaged"
                ) from None
        step = parsed["step"]
        if not (step.is_integer() and step >= 0):
            raise ValueError(
                f"{self.path} line {line}: step = {row['step']!r} is not an env step count; the "
                "file is damaged"
            )
        parsed["step"] = int(step)
        return parsed

    def _write(self, rows: list[Row]) -> None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.columns, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
        atomic_write_text(self.path, buf.getvalue())

    def truncate_after(self, step: int) -> int:
        """Drop rows with a step beyond ``step`` (a resumed run redoes them); returns how many."""
        rows = self.rows()
        kept = [r for r in rows if r["step"] <= step]
        if len(kept) != len(rows):
            self._write(kept)
        return len(rows) - len(kept)

    def last_row(self) -> Row | None:
        """The newest row, or ``None`` when the file holds none (or does not exist)."""
        rows = self.rows()
        return rows[-1] if rows else None


class EvaluationLog(_CsvLog):
    """The evaluation CSV: ``step, percent_mastered, return_00, ..., return_{n-1}``.

    Parameters
    ----------
    path:
        The CSV file (created on the first :meth:`append`).
    n_tasks:
        Number of test tasks (return columns); an existing file with another count is an error.
    mastery:
        False for an evaluation without a threshold: the second column is then ``mean_return``.
    """

    def __init__(self, path: str | os.PathLike[str], n_tasks: int, *, mastery: bool = True):
        self.path = Path(path)
        self.n_tasks = int(n_tasks)
        self.mastery = bool(mastery)
        head = "percent_mastered" if mastery else "mean_return"
        self.columns = ["step", head] + [f"return_{i:02d}" for i in range(n_tasks)]
        if self.path.exists():
            self.rows()  # fail early on a file of another layout

    def _layout(self) -> str:
        return f"{len(self.columns)} columns for {self.n_tasks} test tasks"

    def append(self, step: int, result: EvaluationResult) -> None:
        """Add the row of ``result`` at training step ``step`` (rewrites the file atomically)."""
        if result.returns.shape != (self.n_tasks,):
            raise ValueError(
                f"evaluation has {result.returns.shape} returns, the log expects {self.n_tasks}"
            )
        row: Row = {"step": int(step), self.columns[1]: result.scalars()[self.columns[1]]}
        row.update({f"return_{i:02d}": float(r) for i, r in enumerate(result.returns)})
        self._write([*self.rows(), row])

    def summary(self, row: Row) -> str:
        """``row`` in words: ``50.0% mastered (1/2 test tasks), mean return -80.1``."""
        returns = [row[c] for c in self.columns[2:]]
        mean = sum(returns) / len(returns) if returns else float("nan")
        if not self.mastery:
            return return_text(mean, self.n_tasks)
        percent = row["percent_mastered"]
        counts = (round(percent * self.n_tasks / 100), self.n_tasks)
        return mastery_text(percent, mean, counts)


class RateLog(_CsvLog):
    """The success-metric CSV: ``step, <prefix>_<set>..., mean_return_<set>...``.

    For ball catching: ``step, catch_rate_target, catch_rate_uniform, mean_return_target,
    mean_return_uniform`` (rates in percent, 0-100; returns undiscounted).

    Parameters
    ----------
    path:
        The CSV file (created on the first :meth:`append`).
    sets:
        Names of the test sets, in column order.
    prefix:
        Name of the rate columns.
    return_name:
        Name of the mean-return columns (``mean_discounted_return`` for the point mass).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        sets: list[str],
        prefix: str = "success_rate",
        return_name: str = "mean_return",
    ):
        if not sets:
            raise ValueError("RateLog needs at least one test set name")
        self.path = Path(path)
        self.sets, self.prefix, self.return_name = list(sets), prefix, return_name
        self.columns = (
            ["step"] + [f"{prefix}_{k}" for k in sets] + [f"{return_name}_{k}" for k in sets]
        )
        if self.path.exists():
            self.rows()  # fail early on a file of another layout

    def _layout(self) -> str:
        return f"{self.columns} (test sets {', '.join(self.sets)})"

    def append(self, step: int, result: SuccessEvaluation) -> None:
        """Add the row of ``result`` at training step ``step`` (rewrites the file atomically)."""
        if (list(result.results) != self.sets or result.prefix != self.prefix
                or result.return_name != self.return_name):  # fmt: skip
            raise ValueError(
                f"evaluation has test sets {list(result.results)} (prefix {result.prefix!r}), "
                f"the log expects {self.sets} (prefix {self.prefix!r})"
            )
        row: Row = {"step": int(step), **result.scalars()}
        self._write([*self.rows(), row])

    def summary(self, row: Row) -> str:
        """``row`` in words: ``catch rate (target) 25.0%, mean return 3.2; ...`` (per set)."""
        label = rate_label(self.prefix)
        return "; ".join(
            rate_text(label, k, row[f"{self.prefix}_{k}"], row[f"{self.return_name}_{k}"], None,
                      self.return_name)
            for k in self.sets
        )
