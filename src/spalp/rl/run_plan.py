"""What a training session will do: the run's settings, its config, and where it starts.

A fresh run refuses a directory that already holds one. A resumed run (``resume=True``) must
keep the settings it was started with (:data:`FIXED_ON_RESUME`; without a new config it keeps
its stored one), continues from its newest complete checkpoint, and cannot be shortened below it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spalp.records import read_json
from spalp.rl.config import load_config, resolve_config
from spalp.rl.profiles import TrainingProfile
from spalp.rl.run_files import CKPT_DIR, RUN_FILE

__all__ = ["FIXED_ON_RESUME", "RunPlan", "plan_run", "stored_setting"]

#: Settings that must not change when a run is resumed.
FIXED_ON_RESUME = ("env", "algo", "teacher", "n_envs", "seed", "reward_bound", "config")
#: What a stored run.json without the key means (runs written before the key existed).
_STORED_DEFAULTS = {"algo": "sac"}


def stored_setting(stored: dict[str, Any], key: str) -> Any:
    """Setting ``key`` of a run's ``run.json`` (its default for runs written before the key)."""
    return stored.get(key, _STORED_DEFAULTS.get(key))

Config = str | os.PathLike[str] | dict[str, Any] | None


@dataclass(frozen=True)
class RunPlan:
    """A checked training session.

    Attributes
    ----------
    settings:
        The run's fixed settings (:data:`FIXED_ON_RESUME`), the first keys of ``run.json``.
    cfg:
        The resolved config (defaults < profile < user), see :func:`spalp.rl.config.resolve_config`.
    checkpoint:
        The newest complete checkpoint's state to resume from, or ``None`` (a fresh start).
    """

    settings: dict[str, Any]
    cfg: dict[str, dict[str, Any]]
    checkpoint: dict[str, Any] | None

    @property
    def start(self) -> int:
        """Env steps already done: the checkpoint's step, or 0."""
        return 0 if self.checkpoint is None else int(self.checkpoint["step"])


def plan_run(
    profile: TrainingProfile,
    teacher_key: str,
    run_dir: Path,
    *,
    steps: int,
    n_envs: int,
    seed: int,
    reward_bound: float | None,
    config: Config,
    resume: bool,
    algo: str = "sac",
) -> RunPlan:
    """Check the session against ``run_dir`` (``ValueError`` if refused) and resolve its config."""
    from spalp.rl.callbacks import latest_checkpoint

    user_cfg = load_config(config)
    settings = {
        "env": profile.name,
        "algo": algo,
        "teacher": teacher_key,
        "n_envs": n_envs,
        "seed": seed,
        "reward_bound": reward_bound,
        "config": user_cfg,
    }
    checkpoint = None
    if resume:
        _check_resumable(run_dir, settings, keep_config=config is None)
        checkpoint = latest_checkpoint(run_dir / CKPT_DIR)
        if checkpoint is not None and steps < int(checkpoint["step"]):
            raise ValueError(
                f"steps = {steps} (--steps) is below the newest checkpoint of {run_dir}, at step "
                f"{checkpoint['step']}: a run cannot be shortened; pass --steps "
                f"{checkpoint['step']} or more"
            )
    elif (run_dir / RUN_FILE).exists():
        raise ValueError(
            f"{run_dir} already holds a run; pass resume=True (--resume) to continue it, or "
            "choose another output directory"
        )
    cfg = resolve_config(profile.sac, settings["config"], profile.ppo)
    return RunPlan(settings, cfg, checkpoint)


def _check_resumable(run_dir: Path, settings: dict[str, Any], *, keep_config: bool) -> None:
    """Compare ``settings`` with ``run.json``'s; ``keep_config`` takes the stored config first."""
    run_file = run_dir / RUN_FILE
    if not run_file.is_file():
        raise ValueError(f"cannot resume: {run_dir} holds no run ({RUN_FILE} missing)")
    stored = read_json(run_file)
    if keep_config:
        settings["config"] = stored["config"]
    for key in FIXED_ON_RESUME:
        before = stored_setting(stored, key)
        if before != settings[key]:
            raise ValueError(
                f"cannot resume {run_dir} with {key} = {settings[key]!r}: the run was started "
                f"with {before!r}"
            )
