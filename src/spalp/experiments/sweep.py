"""Sweeps: grids of runs executed by a local process pool or Ray, resumable, with a table.

A sweep directory holds ``sweep.json`` (the list of run specs), ``.lock`` (held while a sweep
runs there) and one run directory per run under ``runs/``. Running a sweep again does only the
runs without a ``summary.json``; runs that failed (``failed.json``) are rerun only when asked.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spalp._lock import LOCK, DirectoryLockedError, directory_lock
from spalp._paths import safe_dir
from spalp._progress import progress_bar
from spalp.experiments.runs import (
    FAILED,
    SUMMARY,
    RunSpec,
    execute_run,
    import_run_kinds,
    is_complete,
    is_failed,
    run_dir_under,
)
from spalp.records import SPEC, SWEEP, read_json, teacher_label, write_json
from spalp.schema import check_int

__all__ = [
    "BACKENDS",
    "LOCK",
    "SweepLockedError",
    "SweepResult",
    "run_sweep",
    "sweep_lock",
    "teacher_label",
]


class SweepLockedError(DirectoryLockedError):
    """Another process holds the sweep directory's lock (``<out>/.lock``)."""


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    specs: every run of the sweep.
    summaries: the ``summary.json`` of every complete run (this call's and earlier ones).
    failures: ``(spec, error)`` of the runs that failed, in this call or (not retried) before.
    skipped: runs already complete before this call.
    previously_failed: how many of ``failures`` are earlier failures that were not retried.
    """

    specs: list[RunSpec]
    summaries: list[dict[str, Any]]
    failures: list[tuple[RunSpec, str]]
    skipped: int
    previously_failed: int = 0

    @property
    def ok(self) -> bool:
        return not self.failures


@contextmanager
def sweep_lock(out: str | Path) -> Iterator[Path]:
    """Hold an exclusive ``flock`` on ``<out>/.lock`` for the duration of the block.

    The kernel releases the lock when its last holder dies (SIGKILL included), so a killed sweep
    leaves no stale lock. Worker processes forked by the local pool share the lock and (on Linux)
    are killed with the sweep (see :func:`_die_with_parent`), so a restarted sweep never races
    orphans of a killed one. Raises :class:`SweepLockedError` at once when another process holds
    it.
    """
    hint = "wait for it to finish, or use another --out directory"
    with directory_lock(out, "sweep directory", hint, error=SweepLockedError, by="sweep") as path:
        yield path


def _die_with_parent() -> None:
    """Pool initializer: ask Linux to SIGKILL this worker when the sweep process dies."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:  # the parent died before prctl took effect
        os._exit(1)


def _worker(spec_dict: dict[str, Any], run_dir: str) -> dict[str, Any]:
    # Importing the kinds registers them in the (possibly fresh) worker process.
    import_run_kinds()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    return execute_run(RunSpec.from_dict(spec_dict), run_dir)


def default_jobs(cpus_per_run: float = 1) -> int:
    """Worker processes for the local pool: usable cores // CPUs per run (at least 1)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    return max(1, int(cores // max(float(cpus_per_run), 1e-9)))


BACKENDS = ("local", "ray")


def run_sweep(
    specs: Sequence[RunSpec],
    out: str | Path,
    *,
    jobs: int | None = None,
    progress: bool = True,
    backend: str = "local",
    retry_failed: bool = False,
    resources: dict[str, float] | None = None,
    ray_options: dict[str, Any] | None = None,
) -> SweepResult:
    """Execute every run of ``specs`` not yet complete under ``out/runs``; gather all summaries.

    Parameters
    ----------
    specs: the runs (their ``relpath`` must differ).
    out: the sweep directory; ``sweep.json`` lists its runs, ``runs/<relpath>`` holds each run.
    jobs: local backend: worker processes (default: cores // ``resources["cpus"]``); Ray backend:
        CPUs of a local Ray instance started here (default: all).
    progress: show a progress bar (runs done, ETA) when tqdm is installed.
    backend: ``"local"`` (process pool) or ``"ray"`` (Ray tasks, the ``ray`` extra).
    retry_failed: rerun the runs whose last attempt failed (``failed.json``); by default they
        are not rerun and are reported again as failures.
    resources: per run, ``{"cpus": float, "gpus": float}`` (Ray: the tasks' ``num_cpus`` /
        ``num_gpus``; local: only ``cpus`` counts, to size the pool).
    ray_options: Ray backend: ``{"address": ..., "transfer": "return" | "shared"}``, see
        :func:`spalp.experiments.ray_backend.run_ray`.

    Notes
    -----
    A second sweep on the same ``out`` while this one runs raises :class:`SweepLockedError`.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    resources = _check_resources(resources)
    if jobs is not None:
        jobs = check_int("jobs", jobs, ge=1)
    out = Path(out)
    specs = list(specs)
    paths = [spec.relpath for spec in specs]
    dupes = {p for p in paths if paths.count(p) > 1}
    if dupes:
        raise ValueError(f"sweep has runs with the same labels and seed: {sorted(map(str, dupes))}")
    with sweep_lock(out):
        return _run_locked(
            specs, paths, out, jobs, progress, backend, retry_failed, resources, ray_options or {}
        )


def _check_resources(resources: dict[str, float] | None) -> dict[str, float]:
    res = {"cpus": 1.0, "gpus": 0.0}
    for key, value in (resources or {}).items():
        if key not in res:
            raise ValueError(f"unknown resource {key!r}; allowed: cpus, gpus")
        if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
            raise ValueError(f"resource {key} must be a number >= 0, got {value!r}")
        res[key] = float(value)
    if res["cpus"] <= 0:
        raise ValueError(f"resource cpus must be > 0, got {res['cpus']:g}")
    return res


def _run_locked(
    specs: list[RunSpec],
    paths: list[Path],
    out: Path,
    jobs: int | None,
    progress: bool,
    backend: str,
    retry_failed: bool,
    resources: dict[str, float],
    ray_options: dict[str, Any],
) -> SweepResult:
    runs = safe_dir(out, out / "runs")  # never through a link left in the sweep directory
    todo = [(s, run_dir_under(runs, s)) for s in specs]
    _check_same_specs(todo)
    _write_listing(out / SWEEP, specs, paths)
    failures: list[tuple[RunSpec, str]] = []
    pending = []
    skipped = 0
    for spec, run_dir in todo:
        if is_complete(run_dir):
            skipped += 1
        elif is_failed(run_dir) and not retry_failed:
            failures.append((spec, f"failed before (not retried): {_failed_error(run_dir)}"))
        else:
            pending.append((spec, run_dir))
    previously_failed = len(failures)
    bar = _bar(len(todo), skipped + previously_failed, progress)
    try:
        if not pending:
            pass
        elif backend == "ray":
            from spalp.experiments.ray_backend import run_ray

            failures += run_ray(
                pending, out, jobs=jobs, resources=resources, tick=lambda: _tick(bar),
                **ray_options,
            )  # fmt: skip
        else:
            failures += _run_local(pending, jobs, resources, bar)
    finally:
        if bar is not None:
            bar.close()
    summaries = [read_json(d / SUMMARY) for _, d in todo if is_complete(d)]
    return SweepResult(
        specs=specs,
        summaries=summaries,
        failures=failures,
        skipped=skipped,
        previously_failed=previously_failed,
    )


def _write_listing(sweep_file: Path, specs: list[RunSpec], paths: list[Path]) -> None:
    """``sweep.json`` lists every run ever asked for in the directory (reruns may extend it)."""
    listing = {str(p): s.to_dict() for s, p in zip(specs, paths, strict=True)}
    if sweep_file.exists():
        try:
            old = read_json(sweep_file).get("runs", {})
        except (ValueError, AttributeError):
            old = {}  # unreadable (not ours): rewritten from this sweep's runs
        listing = {**old, **listing} if isinstance(old, dict) else listing
    write_json(sweep_file, {"runs": listing})


def _check_same_specs(todo: list[tuple[RunSpec, Path]]) -> None:
    """Refuse to reuse a run directory that holds a run of another spec (finished or failed).

    Without this, changing e.g. the length of a sweep and rerunning it in the same directory
    would silently report the old runs.
    """
    stale = []
    for spec, run_dir in todo:
        config = run_dir / SPEC
        if not (is_complete(run_dir) or is_failed(run_dir)) or not config.is_file():
            continue
        try:
            stored = RunSpec.from_dict(read_json(config)).to_dict()
        except (ValueError, KeyError, TypeError):
            stored = None
        if _canonical(stored) != _canonical(spec.to_dict()):
            stale.append(str(run_dir))
    if stale:
        raise ValueError(
            f"{len(stale)} run director{'y holds' if len(stale) == 1 else 'ies hold'} a run of "
            f"another spec (e.g. another length or option): {', '.join(stale[:3])}"
            f"{' ...' if len(stale) > 3 else ''}; use another output directory, or remove them "
            "to redo them with the new spec"
        )


def _canonical(d: Any) -> Any:
    # JSON round trip: tuples become lists, as in a stored config.json.
    return json.loads(json.dumps(d, sort_keys=True, default=str))


def _failed_error(run_dir: Path) -> str:
    try:
        return str(read_json(run_dir / FAILED).get("error", "?"))
    except ValueError:
        return f"unreadable {run_dir / FAILED}"


def _run_local(
    pending: list[tuple[RunSpec, Path]],
    jobs: int | None,
    resources: dict[str, float],
    bar: Any,
) -> list[tuple[RunSpec, str]]:
    failures: list[tuple[RunSpec, str]] = []
    jobs = default_jobs(resources["cpus"]) if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    if jobs == 1:
        for spec, run_dir in pending:
            try:
                execute_run(spec, run_dir)
            except Exception as exc:
                failures.append((spec, repr(exc)))
            _tick(bar)
        return failures
    workers = min(jobs, len(pending))
    with ProcessPoolExecutor(max_workers=workers, initializer=_die_with_parent) as pool:
        futures = {
            pool.submit(_worker, spec.to_dict(), str(run_dir)): spec for spec, run_dir in pending
        }
        remaining = set(futures)
        while remaining:
            done, remaining = wait(remaining, return_when=FIRST_COMPLETED)
            for fut in done:
                exc = fut.exception()
                if exc is not None:
                    # A dead worker (BrokenProcessPool) leaves no failed.json: redone next time.
                    failures.append((futures[fut], repr(exc)))
                _tick(bar)
    return failures


def _bar(total: int, initial: int, enabled: bool):
    return progress_bar(total, enabled, initial=initial, desc="runs", unit="run", file=sys.stderr)


def _tick(bar) -> None:
    if bar is not None:
        bar.update(1)
