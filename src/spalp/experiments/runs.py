"""Runs: one (environment config, teacher config, seed, length), written to one run directory.

A run directory is complete exactly when its ``summary.json`` exists: it is written last and
atomically, so a killed run leaves none and is redone from scratch; a complete run is never redone.
Run kinds are registered in :data:`RUN_KINDS` (``"toy"`` here; RL kinds plug in the same way).
"""

from __future__ import annotations

import shutil
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from spalp.experiments.io import read_json, write_json

__all__ = ["RUN_KINDS", "RunSpec", "execute_run", "is_complete", "register_run_kind"]

SUMMARY = "summary.json"
FAILED = "failed.json"

#: kind -> function(spec, run_dir) -> summary dict (metrics). The runner adds the bookkeeping.
RUN_KINDS: dict[str, Callable[[RunSpec, Path], dict[str, Any]]] = {}


def register_run_kind(kind: str) -> Callable[[Callable], Callable]:
    def decorator(fn: Callable) -> Callable:
        RUN_KINDS[kind] = fn
        return fn

    return decorator


@dataclass(frozen=True)
class RunSpec:
    """What one run does.

    Attributes
    ----------
    kind: run kind (``"toy"``).
    env: environment options (for the toy: :class:`~spalp.envs.HypercubeEnv` keyword arguments).
    teacher: ``{"name": registry name, "options": {...}}``.
    seed: the run's seed (the teacher's seed; the environment's where it draws anything).
    episodes: length of the run (episodes for the toy).
    labels: ``{"env": ..., "teacher": ...}``: names for tables and plots, also the directory names.
    """

    kind: str
    env: dict[str, Any]
    teacher: dict[str, Any]
    seed: int
    episodes: int
    labels: dict[str, str] = field(default_factory=dict)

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
        )


def _safe(name: str) -> str:
    """A directory name for a label: ``spalp(rb=-0.4)`` -> ``spalp-rb-0.4``."""
    name = name.replace("(", "-").replace(")", "").replace("=", "")
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def is_complete(run_dir: Path) -> bool:
    return (Path(run_dir) / SUMMARY).is_file()


def execute_run(spec: RunSpec, run_dir: str | Path, *, progress: bool = False) -> dict[str, Any]:
    """Run ``spec`` into ``run_dir`` unless it is complete; return its summary.

    A failure writes ``failed.json`` with the traceback and re-raises. Partial files of an earlier,
    interrupted attempt are removed first: runs restart from scratch, they do not resume.
    """
    run_dir = Path(run_dir)
    if is_complete(run_dir):
        return read_json(run_dir / SUMMARY)
    if spec.kind not in RUN_KINDS:
        raise ValueError(f"unknown run kind {spec.kind!r}; known: {', '.join(sorted(RUN_KINDS))}")
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    write_json(run_dir / "config.json", spec.to_dict())
    start = time.perf_counter()
    try:
        metrics = RUN_KINDS[spec.kind](spec, run_dir, progress=progress)
    except BaseException as exc:
        if not isinstance(exc, KeyboardInterrupt):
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
