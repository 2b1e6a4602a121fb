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
from spalp.rl.config import (
    check_student_sections,
    check_teacher_sections,
    config_source,
    load_config,
    resolve_config,
)
from spalp.rl.profiles import TrainingProfile
from spalp.rl.run_files import CKPT_DIR, RUN_FILE

__all__ = ["FIXED_ON_RESUME", "RunPlan", "plan_run", "stored_setting"]

#: Settings that must not change when a run is resumed.
FIXED_ON_RESUME = (
    "env", "gym_env", "algo", "teacher", "n_envs", "seed", "reward_bound", "config",
)  # fmt: skip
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
    source:
        Where the user's config came from, in words (``config file x.toml``).
    """

    settings: dict[str, Any]
    cfg: dict[str, dict[str, Any]]
    checkpoint: dict[str, Any] | None
    source: str = "no config"

    def device_source(self, algo: str) -> str:
        """Where ``cfg[algo]["device"]`` came from, in words (for error messages)."""
        if "device" in self.settings["config"].get(algo, {}):
            return f"[{algo}] device of {self.source}"
        return f"the default [{algo}] device"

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
    eval_every: int | None = None,
) -> RunPlan:
    """Check the session against ``run_dir`` (``ValueError`` if refused) and resolve its config.

    Imports neither torch nor Stable-Baselines3. ``eval_every`` (when given) must be the run's
    on resume: the checkpoints and evaluation rows already there follow it.
    """
    from spalp._paths import safe_dir
    from spalp.rl.checkpoints import latest_checkpoint

    safe_dir(run_dir, run_dir / CKPT_DIR, create=False)  # never read or write through a link
    user_cfg = load_config(config)
    source = config_source(config)
    if config is not None:
        check_student_sections(user_cfg, algo, where=source)
        check_teacher_sections(user_cfg, teacher_key, where=source)
    settings = {
        "env": profile.name,
        "algo": algo,
        "teacher": teacher_key,
        "n_envs": n_envs,
        "seed": seed,
        "reward_bound": reward_bound,
        "config": user_cfg,
    }
    if profile.spec is not None:  # a gym env's tasks, test set, threshold (gym_profiles)
        settings["gym_env"] = profile.spec
    checkpoint = None
    if resume:
        _check_resumable(run_dir, settings, keep_config=config is None, eval_every=eval_every)
        if config is None:
            source = f"the run's config ({run_dir / RUN_FILE})"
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
    return RunPlan(settings, cfg, checkpoint, source)


def _check_resumable(
    run_dir: Path, settings: dict[str, Any], *, keep_config: bool, eval_every: int | None
) -> None:
    """Compare ``settings`` (and ``eval_every``) with ``run.json``'s; ``keep_config`` takes the
    stored config first."""
    run_file = run_dir / RUN_FILE
    if not run_file.is_file():
        raise ValueError(f"cannot resume: {run_dir} holds no run ({RUN_FILE} missing)")
    stored = read_json(run_file)
    if not isinstance(stored, dict) or not isinstance(stored.get("config", {}), dict):
        raise ValueError(
            f"{run_file} must hold a JSON object with a 'config' object (the run's settings); "
            "it is damaged"
        )
    if keep_config:
        settings["config"] = stored.get("config", {})
    for key in FIXED_ON_RESUME:
        before = stored_setting(stored, key)
        if key == "gym_env" and isinstance(before, dict) and isinstance(settings.get(key), dict):
            _check_same_gym_env(run_dir, before, settings[key])
        if before != settings.get(key):
            raise ValueError(
                f"cannot resume {run_dir} with {key} = {settings.get(key)!r}: the run was started "
                f"with {before!r}"
            )
    before = stored.get("eval_every")
    if eval_every is not None and before is not None and before != eval_every:
        raise ValueError(
            f"cannot resume {run_dir} with eval_every = {eval_every} (--eval-every): the run "
            f"evaluates and checkpoints every {before!r} steps; pass --eval-every {before!r}"
        )


def _check_same_gym_env(run_dir: Path, before: dict[str, Any], now: dict[str, Any]) -> None:
    """Name the first gym env setting (tasks, threshold, test set, ...) a resume would change."""
    for key in sorted(set(before) | set(now)):
        if before.get(key) != now.get(key):
            shown = "the test set's tasks" if key == "test_tasks" else f"{key} = {now.get(key)!r}"
            was = "" if key == "test_tasks" else f" (the run was started with {before.get(key)!r})"
            raise ValueError(
                f"cannot resume {run_dir} with {shown}{was}; resume with the run's own settings, "
                "or leave out --task and the other gym flags to take them from its run.json"
            )
