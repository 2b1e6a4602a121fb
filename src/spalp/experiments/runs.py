"""Runs: one (environment config, teacher config, seed, length), written to one run directory.

A run directory is complete exactly when its ``summary.json`` exists: it is written last and
atomically, so a killed run leaves none and is redone; a complete run is never redone. A run that
raised has ``failed.json`` (error, traceback) and no ``summary.json``.

Run kinds are registered in :data:`RUN_KINDS` (``"toy"`` in :mod:`spalp.experiments.toy`,
``"stump-tracks"`` and ``"ball-catching"`` in :mod:`spalp.experiments.rl_runs`). A kind registered
with ``resumable=True`` keeps the partial files of an interrupted attempt and continues from them
(the RL kinds resume from their last checkpoint); the others restart from scratch.
"""

from __future__ import annotations

import json
import shutil
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from spalp._paths import safe_dir
from spalp.records import FAILED, SPEC, SUMMARY, read_json, write_format, write_json

__all__ = [
    "FAILED",
    "RESUMABLE_KINDS",
    "RUN_KINDS",
    "SUMMARY",
    "RunSpec",
    "execute_run",
    "import_run_kinds",
    "is_complete",
    "is_failed",
    "register_run_kind",
    "run_dir_under",
]


#: kind -> function(spec, run_dir) -> summary dict (metrics). The runner adds the bookkeeping.
RUN_KINDS: dict[str, Callable[..., dict[str, Any]]] = {}
#: Kinds whose interrupted runs continue from their partial files instead of restarting.
RESUMABLE_KINDS: set[str] = set()
#: Modules that register run kinds; :func:`import_run_kinds` imports them (in worker processes).
KIND_MODULES = ("spalp.experiments.toy", "spalp.experiments.rl_runs")


def register_run_kind(kind: str, *, resumable: bool = False) -> Callable[[Callable], Callable]:
    """Decorator: ``fn(spec, run_dir, *, progress) -> metrics`` runs the runs of ``kind``.

    ``resumable=True``: an interrupted run's directory is kept and ``fn`` is called on it again
    (it must continue from what it finds there); otherwise the directory is cleared first.
    """

    def decorator(fn: Callable) -> Callable:
        RUN_KINDS[kind] = fn
        if resumable:
            RESUMABLE_KINDS.add(kind)
        else:
            RESUMABLE_KINDS.discard(kind)
        return fn

    return decorator


def import_run_kinds() -> None:
    """Import every module that registers run kinds (a fresh worker process knows none)."""
    import importlib

    for module in KIND_MODULES:
        importlib.import_module(module)


@dataclass(frozen=True)
class RunSpec:
    """What one run does.

    Attributes
    ----------
    kind: run kind (``"toy"``, ``"stump-tracks"``, ``"ball-catching"``).
    env: environment options (for the toy: :class:`~spalp.envs.HypercubeEnv` keyword arguments;
        for RL kinds the training config's ``[env]`` section).
    teacher: ``{"name": registry name, "options": {...}}``.
    seed: the run's seed (the teacher's seed; the environment's where it draws anything).
    episodes: length of the run: episodes for the toy, env steps for RL kinds.
    labels: ``{"env": ..., "teacher": ...}``: names for tables and plots, also the directory names.
    options: options of the run kind that are neither env nor teacher (RL: ``eval_every``,
        ``n_envs``, ``vec_env``, ``config``); empty for the toy.
    """

    kind: str
    env: dict[str, Any]
    teacher: dict[str, Any]
    seed: int
    episodes: int
    labels: dict[str, str] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def length(self) -> int:
        """Episodes (toy) or env steps (RL kinds): the run's length."""
        return self.episodes

    @property
    def relpath(self) -> Path:
        env = self.labels.get("env", "env")
        teacher = self.labels.get("teacher", self.teacher["name"])
        return Path(_safe(env)) / _safe(teacher) / f"seed{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunSpec:
        return cls(
            kind=d["kind"],
            env=dict(d["env"]),
            teacher={
                "name": d["teacher"]["name"],
                "options": dict(d["teacher"].get("options", {})),
            },
            seed=int(d["seed"]),
            episodes=int(d["episodes"]),
            labels=dict(d.get("labels", {})),
            options=dict(d.get("options", {})),
        )


#: Longest directory name made from a label (file systems allow 255 bytes).
MAX_LABEL_DIR = 120


def _safe(name: str) -> str:
    """A directory name for a label: ``spalp(rb=-0.4)`` -> ``spalp-rb-0.4``.

    Anything but letters, digits, ``-``, ``_`` and ``.`` becomes ``_``; a name made of dots only
    (``.``, ``..``) or empty would name no directory of its own and is refused, as is one too
    long for a file system. Paths built from it are checked again after resolution by
    :func:`run_dir_under`.
    """
    text = str(name)
    safe = text.replace("(", "-").replace(")", "").replace("=", "")
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in safe)
    if not safe.strip("."):
        raise ValueError(f"label {text!r} cannot name a run directory: use letters or digits")
    if len(safe) > MAX_LABEL_DIR:
        raise ValueError(
            f"label {text[:40]!r}... is {len(safe)} characters long; labels name run directories "
            f"and may have at most {MAX_LABEL_DIR}"
        )
    return safe


def run_dir_under(root: str | Path, spec: RunSpec) -> Path:
    """``<root>/<spec.relpath>``, refusing any run directory that resolves outside ``root``.

    The check is made on the resolved paths (``..``, symbolic links), whatever the labels are,
    and no existing component below ``root`` may be a symbolic link, even one pointing inside.
    """
    root = Path(root)
    run_dir = root / spec.relpath
    safe_dir(root, run_dir, create=False)
    base = root.resolve()
    resolved = run_dir.resolve()
    if resolved == base or base not in resolved.parents:
        raise ValueError(
            f"run directory {run_dir} (labels {spec.labels}) resolves to {resolved}, outside "
            f"{base}; refusing to write there"
        )
    return run_dir


def _canonical(d: dict[str, Any]) -> Any:
    # JSON round trip: tuples become lists, as in a stored config.json.
    return json.loads(json.dumps(d, sort_keys=True, default=str))


def is_complete(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` holds a finished run (its ``summary.json``)."""
    return (Path(run_dir) / SUMMARY).is_file()


def is_failed(run_dir: str | Path) -> bool:
    """Whether the last attempt of the run in ``run_dir`` raised (``failed.json``, no summary)."""
    return (Path(run_dir) / FAILED).is_file() and not is_complete(run_dir)


def execute_run(spec: RunSpec, run_dir: str | Path, *, progress: bool = False) -> dict[str, Any]:
    """Run ``spec`` into ``run_dir`` unless it is complete; return its summary.

    A failure writes ``failed.json`` with the traceback and re-raises. Partial files of an earlier,
    interrupted or failed attempt are removed first (runs restart from scratch), except for
    resumable kinds (:data:`RESUMABLE_KINDS`), which continue from them when the run's
    ``config.json`` is the same spec (another spec there is an error, never overwritten).
    """
    run_dir = Path(run_dir)
    if is_complete(run_dir):
        return read_json(run_dir / SUMMARY)
    if spec.kind not in RUN_KINDS:
        raise ValueError(f"unknown run kind {spec.kind!r}; known: {', '.join(sorted(RUN_KINDS))}")
    config = run_dir / SPEC
    if spec.kind in RESUMABLE_KINDS and config.is_file():
        stored = read_json(config)
        if _canonical(stored) != _canonical(spec.to_dict()):
            raise ValueError(
                f"{run_dir} holds an unfinished run of another spec ({config}); remove the "
                "directory to start this one there"
            )
        (run_dir / FAILED).unlink(missing_ok=True)
    else:
        if run_dir.exists():
            shutil.rmtree(run_dir)
        run_dir.mkdir(parents=True)
        write_format(run_dir, spec.kind)
        write_json(config, spec.to_dict())
    start = time.perf_counter()
    try:
        metrics = RUN_KINDS[spec.kind](spec, run_dir, progress=progress)
    except BaseException as exc:
        if not isinstance(exc, KeyboardInterrupt | SystemExit):  # stopped, not failed
            write_json(
                run_dir / FAILED,
                {"error": repr(exc), "traceback": traceback.format_exc(), "spec": spec.to_dict()},
            )
        raise
    summary = {
        **metrics,
        "episodes": spec.episodes,
        "seed": spec.seed,
        "kind": spec.kind,
        "teacher": spec.teacher["name"],
        "labels": spec.labels,
        "wall_seconds": time.perf_counter() - start,
    }
    write_json(run_dir / SUMMARY, summary)
    return summary
