"""``spalp train point-mass --algo jax-ppo``: one run of the JAX PPO student.

The run is a batch of one (:mod:`spalp.rl.jax_runs`, ``width`` 1 unless given) with the same
settings as the SB3 PPO path: the ``[ppo]`` section of the config (mapped onto
:class:`~spalp.rl.jax_ppo.PPOConfig`: ``batch_size`` gives ``n_minibatches = n_steps * n_envs /
batch_size``; ``activation`` must be ``tanh`` and ``device`` ``cpu``: the JAX path runs on JAX's
default device), the ``[teacher]`` options and ``[evaluation] seed``. Other sections (``[sac]``,
``[env]``, ``[checkpoint]``, ``[logging]``, other ``[evaluation]`` keys) have no meaning here
and are refused rather than ignored.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from spalp.records import SETTINGS
from spalp.rl.config import config_source, load_config, resolve_config
from spalp.rl.jax_records import JAX_TEACHER_OPTIONS
from spalp.rl.profiles import TrainingProfile
from spalp.rl.teachers import teacher_options

__all__ = ["ppo_config", "train_jax"]

#: Config sections (and their keys, ``None``: any) the jax-ppo student reads.
SECTIONS = {"ppo": None, "teacher": None, "evaluation": ("seed",)}


def ppo_config(ppo: dict[str, Any], n_envs: int, where: str) -> Any:
    """The :class:`~spalp.rl.jax_ppo.PPOConfig` of a resolved ``[ppo]`` section."""
    from spalp.rl.jax_ppo import PPOConfig

    if ppo["activation"] != "tanh":
        raise ValueError(f"{where}: [ppo] activation = {ppo['activation']!r}; jax-ppo has tanh")
    if ppo["device"] != "cpu":
        raise ValueError(f"{where}: [ppo] device = {ppo['device']!r}; jax-ppo runs on JAX's "
                         "default device, leave device at 'cpu'")  # fmt: skip
    batch = ppo["n_steps"] * n_envs
    if batch % ppo["batch_size"]:
        raise ValueError(f"{where}: [ppo] batch_size = {ppo['batch_size']} does not divide "
                         f"n_steps x n_envs = {batch}")  # fmt: skip
    grad = ppo["max_grad_norm"]
    return PPOConfig(
        n_steps=ppo["n_steps"], n_envs=n_envs, n_epochs=ppo["n_epochs"],
        n_minibatches=batch // ppo["batch_size"], gamma=ppo["gamma"],
        gae_lambda=ppo["gae_lambda"], clip_range=ppo["clip_range"], vf_coef=ppo["vf_coef"],
        ent_coef=ppo["ent_coef"], learning_rate=ppo["learning_rate"],
        max_grad_norm=None if grad == "none" else grad, hidden=tuple(ppo["net_arch"]),
    )  # fmt: skip


def _check_sections(user: dict[str, Any], where: str) -> None:
    for section, values in user.items():
        if section not in SECTIONS:
            raise ValueError(f"{where}: [{section}] has no meaning for the jax-ppo student; it "
                             f"reads {', '.join(f'[{s}]' for s in SECTIONS)}")  # fmt: skip
        allowed = SECTIONS[section]
        extra = [] if allowed is None else [k for k in values if k not in allowed]
        if extra:
            raise ValueError(f"{where}: [{section}] {', '.join(extra)}: the jax-ppo student "
                             f"reads only {', '.join(allowed)} there")  # fmt: skip


def train_jax(
    profile: TrainingProfile,
    teacher_key: str,
    *,
    steps: int,
    eval_every: int,
    n_envs: int,
    seed: int,
    out: str | os.PathLike[str],
    reward_bound: float | None,
    config: Any,
    resume: bool,
    progress: bool,
    width: int = 1,
) -> Path:
    """Train one ``jax-ppo`` run of ``profile`` (the point mass only); returns its directory."""
    from spalp.rl.jax_runs import JaxRun, train_runs

    if profile.name != "point-mass":
        raise ValueError(f"the jax-ppo student trains the point-mass profile only, not "
                         f"{profile.name!r}")  # fmt: skip
    where = config_source(config)
    user = load_config(config)
    _check_sections(user, where)
    cfg = resolve_config(profile.sac, user, profile.ppo)
    options = teacher_options(profile, teacher_key, reward_bound, cfg)
    given = user.get("teacher", {})
    own = {**{k: v for k, v in given.items() if not isinstance(v, dict)},
           **given.get(teacher_key, {})}  # fmt: skip
    for key, value in JAX_TEACHER_OPTIONS.get(teacher_key, {}).items():
        if key not in own:  # a value in the config wins
            options[key] = value
    ppo = ppo_config(cfg["ppo"], n_envs, where)
    run_dir = Path(out)
    if resume and not (run_dir / SETTINGS).is_file():
        raise ValueError(f"cannot resume: {run_dir} holds no run ({SETTINGS} missing)")
    train_runs(
        [JaxRun(teacher_key, seed, run_dir, options)], steps=steps, eval_every=eval_every,
        n_envs=n_envs, width=width, config=ppo, resume=resume,
        eval_seed=cfg["evaluation"]["seed"], progress=progress, user_config=user,
    )  # fmt: skip
    return run_dir
