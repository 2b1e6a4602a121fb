"""The Ray backend of :func:`spalp.experiments.sweep.run_sweep`: each run is one Ray task.

Needs the ``ray`` extra (``pip install 'spalp-rl[ray]'``); Ray is imported only when a sweep uses
this backend. Each task declares the run's resources (``num_cpus``, optional ``num_gpus``), so Ray
places as many runs on a node as its CPUs / GPUs allow.

How results reach the sweep directory (``transfer``):

``"return"`` (default; works everywhere)
    The task runs in a temporary directory on its worker node and returns every file of the run
    directory as bytes; the driver writes them under ``<out>/runs/<run>/`` atomically, the
    ``summary.json`` last, so the run becomes complete only once all its files are there. For a
    resumable kind (RL) the driver first ships the files of an interrupted attempt to the task,
    which continues from them. Only the driver needs to reach ``<out>``; the price is that a
    run's files travel through Ray's object store (keep RL replay buffers out of checkpoints) and
    the progress of a run in flight is lost if the driver dies.
``"shared"``
    Workers write straight into ``<out>/runs/<run>/``: every node must see ``<out>`` at the same
    absolute path (NFS, a cluster file system, or a one-machine cluster). After each task the
    driver checks that the run's ``summary.json`` is visible to it and reports the run as failed
    otherwise, naming this cause. RL runs then checkpoint into the shared directory and a killed
    sweep resumes them from there.

The driver connects to ``address`` (``None``: start a local Ray instance with ``jobs`` CPUs, or use
the one already started in this process by ``ray.init``; ``"auto"``: the cluster of this node;
``"ray://host:10001"``: Ray Client). Worker nodes need ``spalp`` (and the extras its run kinds
use) installed in the same Python environment as the driver's.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from spalp._atomic import atomic_write_bytes
from spalp._lock import LOCK
from spalp.experiments.runs import (
    RESUMABLE_KINDS,
    SUMMARY,
    RunSpec,
    execute_run,
    import_run_kinds,
    is_complete,
)

__all__ = ["TRANSFERS", "collect_files", "run_ray", "write_files"]

TRANSFERS = ("return", "shared")


def collect_files(run_dir: str | Path) -> dict[str, bytes]:
    """Every file below ``run_dir``, ``{path relative to run_dir (posix): content}``.

    Temporary files of atomic writes and lock files (they belong to the worker's process) stay.
    """
    run_dir = Path(run_dir)
    return {
        p.relative_to(run_dir).as_posix(): p.read_bytes()
        for p in sorted(run_dir.rglob("*"))
        if p.is_file() and not p.name.endswith(".tmp") and p.name != LOCK
    }


def write_files(run_dir: str | Path, files: dict[str, bytes]) -> None:
    """Replace ``run_dir`` by ``files`` (from :func:`collect_files`); ``summary.json`` last.

    Each file is written atomically; a driver killed part-way leaves no ``summary.json``, so the
    run counts as unfinished and is redone.
    """
    run_dir = Path(run_dir)
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    for name in sorted(files, key=lambda n: n == SUMMARY):  # summary.json sorts last
        target = run_dir / name
        if run_dir.resolve() not in target.resolve().parents:
            raise ValueError(f"refusing to write {name!r} outside the run directory {run_dir}")
        atomic_write_bytes(target, files[name])


def _task(spec_dict: dict[str, Any], run_dir: str | None, files: dict[str, bytes] | None) -> dict:
    """Body of a Ray task: run into ``run_dir`` (shared) or into a temporary directory (return).

    Run failures are returned as data (``ok=False`` with the error); the run directory then holds
    ``failed.json`` with the traceback, as with the local backend.
    """
    import_run_kinds()
    spec = RunSpec.from_dict(spec_dict)
    if run_dir is not None:
        try:
            execute_run(spec, run_dir)
        except Exception as exc:
            return {"ok": False, "error": repr(exc)}
        return {"ok": True}
    with tempfile.TemporaryDirectory(prefix="spalp-run-") as tmp:
        local = Path(tmp) / "run"
        if files:
            write_files(local, files)
        result: dict[str, Any] = {"ok": True}
        try:
            execute_run(spec, local)
        except Exception as exc:
            result = {"ok": False, "error": repr(exc)}
        result["files"] = collect_files(local)
        return result


def run_ray(
    pending: list[tuple[RunSpec, Path]],
    out: Path,
    *,
    jobs: int | None = None,
    resources: dict[str, float] | None = None,
    tick: Callable[[], None] = lambda: None,
    address: str | None = None,
    transfer: str = "return",
    temp_dir: str | None = None,
) -> list[tuple[RunSpec, str]]:
    """Run ``pending`` ``(spec, run_dir)`` pairs as Ray tasks; return the failures.

    Parameters
    ----------
    pending: the runs to do; ``run_dir`` is the run's directory on the driver (under ``out``).
    out: the sweep directory (for messages).
    jobs: CPUs of a local Ray instance started here (``None``: all of the machine's).
    resources: per task ``{"cpus": ..., "gpus": ...}`` (``num_cpus`` / ``num_gpus``).
    tick: called once per finished run (progress bar).
    address: Ray address (``None``, ``"auto"``, ``"ray://..."``), see the module docstring.
    transfer: ``"return"`` or ``"shared"``, see the module docstring.
    temp_dir: Ray's temporary directory for a local instance started here (default: Ray's).
    """
    if transfer not in TRANSFERS:
        raise ValueError(f"transfer must be one of {', '.join(TRANSFERS)}, got {transfer!r}")
    try:
        import ray
    except ImportError as exc:
        raise ValueError(
            f"the ray backend needs Ray: pip install 'spalp-rl[ray]' ({exc})"
        ) from exc
    resources = {"cpus": 1.0, "gpus": 0.0, **(resources or {})}
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"address": address, "log_to_driver": False}
        if address is None:
            kwargs["num_cpus"] = jobs
            kwargs["include_dashboard"] = False  # nothing to look at for a sweep's lifetime
            if temp_dir is not None:
                kwargs["_temp_dir"] = str(Path(temp_dir).resolve())
        ray.init(**kwargs)
        started = True
    task_options: dict[str, Any] = {"num_cpus": resources["cpus"], "max_retries": 0}
    if resources["gpus"] > 0:
        task_options["num_gpus"] = resources["gpus"]
    remote = ray.remote(_task).options(**task_options)
    failures: list[tuple[RunSpec, str]] = []
    refs: dict[Any, tuple[RunSpec, Path]] = {}
    try:
        for spec, run_dir in pending:
            if transfer == "shared":
                ref = remote.remote(spec.to_dict(), str(Path(run_dir).resolve()), None)
            else:
                # Resumable kinds continue from the files of an interrupted attempt.
                files = (
                    collect_files(run_dir)
                    if spec.kind in RESUMABLE_KINDS and Path(run_dir).is_dir()
                    else None
                )
                ref = remote.remote(spec.to_dict(), None, files)
            refs[ref] = (spec, Path(run_dir))
        remaining = list(refs)
        while remaining:
            done, remaining = ray.wait(remaining, num_returns=1)
            for ref in done:
                spec, run_dir = refs.pop(ref)
                error = _finish(ray, ref, run_dir, transfer, out)
                if error is not None:
                    failures.append((spec, error))
                tick()
    finally:
        for ref in refs:  # interrupted: do not leave tasks running for nobody
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
    return failures


def _finish(ray: Any, ref: Any, run_dir: Path, transfer: str, out: Path) -> str | None:
    """Bring the result of one task home; the error message of a failed run, else ``None``."""
    try:
        result = ray.get(ref)
    except Exception as exc:  # the task itself died (worker crash, lost node): redone next time
        return f"Ray task failed: {exc!r}"
    if transfer == "return":
        write_files(run_dir, result["files"])
    if not result["ok"]:
        return result["error"]
    if not is_complete(run_dir):
        return (
            f"the task finished but {run_dir / SUMMARY} is not visible to the driver: {out} is "
            "not shared with the worker nodes at the same path; use transfer 'return'"
        )
    return None
