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

The driver connects to ``address``: ``None`` (or ``"local"``) starts a fresh local Ray instance
with ``jobs`` CPUs, always (``ray.init(address="local")``: neither ``RAY_ADDRESS`` nor the
``ray_current_cluster`` file a cluster left in Ray's temporary folder makes it join a cluster),
unless this process already called ``ray.init``, whose instance is then used; ``"auto"``: the
cluster of this node (``RAY_ADDRESS`` if set, else the last ``ray start`` here);
``"ray://host:10001"``: Ray Client. Worker nodes need ``spalp`` (and the extras its run kinds
use) installed in the same Python environment as the driver's.

Lost nodes (:data:`SYSTEM_RETRIES`): a task whose worker process or node dies, or whose result
is lost with its node, is run again by Ray itself (the tasks' ``max_retries``; ``retry_exceptions
= False``, so an exception is never retried: the task returns a run's own error as data, and the
run then has ``failed.json``). Ray resubmits the task with the arguments it was first given, so a
retried ``"return"`` task starts from the files the driver holds; a retried ``"shared"`` task
finds what the lost attempt left in the shared run directory and treats it like the files of a
killed sweep (a toy run restarts from scratch, an RL run resumes from its newest checkpoint, both
written atomically). A system failure that outlives the retries is reported as failed, with a
message saying so, but writes no ``failed.json``: the run is unfinished, and rerunning the same
sweep (no ``--retry-failed`` needed) does it.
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
    FAILED,
    RESUMABLE_KINDS,
    SUMMARY,
    RunSpec,
    execute_run,
    import_run_kinds,
    is_complete,
)
from spalp.schema import check_int

__all__ = ["SYSTEM_RETRIES", "TRANSFERS", "collect_files", "run_ray", "write_files"]

TRANSFERS = ("return", "shared")
#: How many times Ray runs a task again after a system failure (its worker or node died, its
#: result was lost): Ray's own ``max_retries``; a run that raised is never retried.
SYSTEM_RETRIES = 3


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
        except BaseException:
            # The worker is being stopped (Ray turns a SIGTERM into SystemExit): not an error of
            # the run, whose failed.json would keep a plain rerun from redoing it. Ray retries it.
            (Path(run_dir) / FAILED).unlink(missing_ok=True)
            raise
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
    max_retries: int = SYSTEM_RETRIES,
) -> list[tuple[RunSpec, str]]:
    """Run ``pending`` ``(spec, run_dir)`` pairs as Ray tasks; return the failures.

    Parameters
    ----------
    pending: the runs to do; ``run_dir`` is the run's directory on the driver (under ``out``).
    out: the sweep directory (for messages).
    jobs: CPUs of a local Ray instance started here (``None``: all of the machine's).
    resources: per task ``{"cpus": ..., "gpus": ...}`` (``num_cpus`` / ``num_gpus``).
    tick: called once per finished run (progress bar).
    address: Ray address (``None`` / ``"local"``: a fresh local instance; ``"auto"``,
        ``"ray://..."``), see the module docstring.
    transfer: ``"return"`` or ``"shared"``, see the module docstring.
    temp_dir: Ray's temporary directory for a local instance started here (default: Ray's).
    max_retries: how many times Ray reruns a task after a system failure (not after an error of
        the run), see the module docstring.
    """
    if transfer not in TRANSFERS:
        raise ValueError(f"transfer must be one of {', '.join(TRANSFERS)}, got {transfer!r}")
    max_retries = check_int("max_retries", max_retries, ge=0)
    try:
        import ray
    except ImportError as exc:
        raise ValueError(
            f"the ray backend needs Ray: pip install 'spalp-rl[ray]' ({exc})"
        ) from exc
    resources = {"cpus": 1.0, "gpus": 0.0, **(resources or {})}
    started = _init(ray, address, jobs, temp_dir)
    task_options: dict[str, Any] = {
        "num_cpus": resources["cpus"],
        "max_retries": max_retries,  # system failures only:
        "retry_exceptions": False,  # an exception raised by the task is not retried
    }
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
                error = _finish(ray, ref, run_dir, transfer, out, max_retries)
                if error is not None:
                    failures.append((spec, error))
                tick()
    finally:
        for ref in refs:  # interrupted: do not leave tasks running for nobody
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
    return failures


def _init(ray: Any, address: str | None, jobs: int | None, temp_dir: str | None) -> bool:
    """Connect to Ray unless this process already is; whether this call started it."""
    if ray.is_initialized():
        return False
    local = address in (None, "local")
    # "local": a new instance whatever RAY_ADDRESS or a stale ray_current_cluster file says.
    kwargs: dict[str, Any] = {"address": "local" if local else address, "log_to_driver": False}
    if local:
        kwargs["num_cpus"] = jobs
        kwargs["include_dashboard"] = False  # nothing to look at for a sweep's lifetime
        if temp_dir is not None:
            kwargs["_temp_dir"] = str(Path(temp_dir).resolve())
    ray.init(**kwargs)
    return True


def _finish(
    ray: Any, ref: Any, run_dir: Path, transfer: str, out: Path, max_retries: int
) -> str | None:
    """Bring the result of one task home; the error message of a failed run, else ``None``.

    Nothing is written for a task that Ray could not bring to an end: the run stays unfinished
    (no ``failed.json``) and the next sweep redoes it.
    """
    try:
        result = ray.get(ref)
    except Exception as exc:
        if _is_system_failure(ray, exc):
            return _system_failure_message(exc, max_retries)
        return f"Ray task failed: {exc!r}"  # raised outside the run (e.g. an import): redone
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


def _is_system_failure(ray: Any, exc: BaseException) -> bool:
    """Whether ``exc`` (from ``ray.get``) is Ray's, not the task's: a dead worker or node, a lost
    object or owner (``WorkerCrashedError``, ``NodeDiedError``, ``ObjectLostError``, ...), every
    ``RayError`` but a ``RayTaskError``, which wraps an exception the task raised."""
    errors = ray.exceptions
    return isinstance(exc, errors.RayError) and not isinstance(exc, errors.RayTaskError)


def _system_failure_message(exc: BaseException, max_retries: int) -> str:
    lines = str(exc).strip().splitlines() or [""]
    retried = f"still failing after {max_retries} retr{'y' if max_retries == 1 else 'ies'}"
    return (
        f"system failure, not an error of the run ({type(exc).__name__}: {lines[0][:300]}; "
        f"{retried}): a worker or node died or its result was lost; no failed.json is written, "
        "the run is unfinished and rerunning the same sweep retries it (no --retry-failed needed)"
    )
