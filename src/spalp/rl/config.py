"""The ``spalp train`` configuration: schema, defaults, file loading and validation.

A config file (TOML, YAML or JSON, chosen by its suffix) has up to seven sections, each optional;
unknown sections or keys, and bad values, are a ``ValueError`` naming the file, the key and what
is allowed. Values are checked by the shared schema (:data:`SCHEMA`, built from
:class:`spalp.schema.Field`): a bool is not a number, an integer key takes no float,
counts have maxima, strings are not booleans::

    [sac]                 # Stable-Baselines3 SAC settings
    learning_rate = 1e-3
    buffer_size = 2000000
    batch_size = 1000
    gamma = 0.99
    tau = 0.005
    ent_coef = 0.005      # a float (fixed) or "auto" (SB3's learned coefficient)
    learning_starts = 10000
    train_freq = 10       # vec-env steps between training phases
    gradient_steps = "auto"   # "auto" = n_envs: one gradient step per 10 env transitions
    net_arch = [400, 300]
    activation = "relu"   # relu | tanh | elu | leaky_relu
    device = "auto"

    [ppo]                 # Stable-Baselines3 PPO settings (``--algo ppo``)
    learning_rate = 2.5e-4
    n_steps = 2048        # env steps per rollout (over all workers: n_steps * n_envs)
    batch_size = 64       # minibatch size
    n_epochs = 8
    gamma = 0.95
    gae_lambda = 0.99
    clip_range = 0.2
    ent_coef = 0.0
    vf_coef = 1.0
    max_grad_norm = "none"    # a float, or "none": no gradient-norm clipping
    net_arch = [64, 64]
    activation = "tanh"
    device = "cpu"

    [teacher]             # constructor options of the teacher (see spalp.teachers)
    fit_rate = 250        # options here go to whichever teacher is trained ...
    [teacher.spalp]       # ... options for the trained teacher (another's table is refused)
    reward_bound = -0.1

    [env]
    max_episode_steps = 2000  # None / absent: the registered limit
    kwargs = {}           # gym.make keyword arguments
    id = "gym:Pendulum-v1"    # the env, instead of spalp train's ENV (a profile or gym:<ID>)
    [env.task]            # gym:<ID> envs: each task dimension, an attribute of env.unwrapped
    g = [8.0, 12.0]

    [evaluation]
    n_tasks = 50          # evaluate the first n tasks of the test set (of each, if several)
    threshold = 230.0     # "mastered" when the return is above it (default: the profile's)
    max_episode_steps = 2000  # test episode limit (default: the training env's)
    seed = 0              # test episode i is reset with seed + i (and seeds stochastic actions)
    deterministic = true  # mean actions (default: the profile's; ball catching samples actions)
    test_set = "original" # a named test set of the profile; gym:<ID> envs: a test-set JSON file

    [checkpoint]
    keep_models = 2       # model files kept (the newest); 0 keeps all. Teacher states are all kept
    save_replay_buffer = false

    [logging]
    tensorboard = true    # TensorBoard event files in RUN_DIR/tb (else SB3 CSV logs there)

Defaults are in :data:`SAC_DEFAULTS` (the reference SAC settings for the walker),
:data:`PPO_DEFAULTS` (the point mass's reference PPO settings) and :data:`DEFAULTS`; a
:class:`~spalp.rl.profiles.TrainingProfile` may override them per env. Both learners' sections are
always resolved; the run's algorithm (``--algo``) decides which one is used.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from spalp.schema import (
    MAX_STEPS,
    N_ENVS,
    REWARD_BOUND,
    SEED,
    STEPS,
    Field,
    check_table,
)
from spalp.schema import load_config as read_config_file

__all__ = [
    "ALGOS",
    "DEFAULTS",
    "PPO_DEFAULTS",
    "SAC_DEFAULTS",
    "SCHEMA",
    "TRAIN_ARGS",
    "VEC_ENV_KINDS",
    "check_student_sections",
    "check_teacher_sections",
    "config_source",
    "load_config",
    "resolve_config",
]

#: The students ``spalp train --algo`` trains (Stable-Baselines3 algorithms).
ALGOS = ("sac", "ppo")
#: The kinds of vectorised env ``spalp train --vec-env`` takes (see :mod:`spalp.rl.vec`).
VEC_ENV_KINDS = ("dummy", "subproc")

#: SAC settings: the closest SB3 equivalents of the ALP-GMM paper's Spinning Up SAC
#: (Portelas et al., CoRL 2019; their code, flowersteam/teachDeepRL).
SAC_DEFAULTS: dict[str, Any] = {
    "learning_rate": 1e-3,
    "buffer_size": 2_000_000,
    "batch_size": 1000,
    "gamma": 0.99,
    "tau": 0.005,
    "ent_coef": 0.005,
    "learning_starts": 10_000,
    "train_freq": 10,
    "gradient_steps": "auto",
    "net_arch": [400, 300],
    "activation": "relu",
    "device": "auto",
}

#: PPO settings: SB3 equivalents of SPDL's point-mass PPO2 (Klink et al.'s psclklnk/spdl):
#: 2048 steps per iteration, 8 epochs of 32 minibatches (64 transitions), GAE lambda 0.99,
#: gamma 0.95, value-function coefficient 1, no value clipping, no entropy bonus, no
#: gradient-norm clipping, [64, 64] tanh networks; learning rate and clip range are the old
#: library's defaults.
PPO_DEFAULTS: dict[str, Any] = {
    "learning_rate": 2.5e-4,
    "n_steps": 2048,
    "batch_size": 64,
    "n_epochs": 8,
    "gamma": 0.95,
    "gae_lambda": 0.99,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 1.0,
    "max_grad_norm": "none",
    "net_arch": [64, 64],
    "activation": "tanh",
    "device": "cpu",
}

DEFAULTS: dict[str, dict[str, Any]] = {
    "sac": SAC_DEFAULTS,
    "ppo": PPO_DEFAULTS,
    "teacher": {},
    "env": {"max_episode_steps": None, "kwargs": {}},
    "evaluation": {
        "n_tasks": None,
        "threshold": None,
        "max_episode_steps": None,
        "seed": 0,
        "deterministic": None,
        "test_set": None,
    },
    "checkpoint": {"keep_models": 2, "save_replay_buffer": False},
    "logging": {"tensorboard": True},
}

ACTIVATIONS = ("relu", "tanh", "elu", "leaky_relu")
#: Most env steps of one episode.
MAX_EPISODE_STEPS = 10**8

#: Each section's keys (the shared :class:`~spalp.schema.Field` schema); the
#: ``[teacher]`` section is checked by the teacher's constructor.
SCHEMA: dict[str, dict[str, Field]] = {
    "sac": {
        "learning_rate": Field(float, gt=0),
        "buffer_size": Field(int, ge=1, le=10**9),
        "batch_size": Field(int, ge=1, le=10**7),
        "gamma": Field(float, ge=0, le=1),
        "tau": Field(float, gt=0, le=1),
        "ent_coef": Field(float, gt=0, also=("auto",)),
        "learning_starts": Field(int, ge=0, le=MAX_STEPS),
        "train_freq": Field(int, ge=1, le=10**7, help="vec-env steps"),
        "gradient_steps": Field(int, ge=1, le=10**7, also=("auto",)),
        "net_arch": Field(int, ge=1, le=10**5, many="list"),
        "activation": Field(str, choices=ACTIVATIONS),
        "device": Field(str, help="a torch device"),
    },
    "ppo": {
        "learning_rate": Field(float, gt=0),
        "n_steps": Field(int, ge=2, le=10**7, help="env steps per worker and rollout"),
        "batch_size": Field(int, ge=2, le=10**7),
        "n_epochs": Field(int, ge=1, le=10**4),
        "gamma": Field(float, ge=0, le=1),
        "gae_lambda": Field(float, ge=0, le=1),
        "clip_range": Field(float, gt=0),
        "ent_coef": Field(float, ge=0),
        "vf_coef": Field(float, ge=0),
        "max_grad_norm": Field(float, gt=0, also=("none",)),
        "net_arch": Field(int, ge=1, le=10**5, many="list"),
        "activation": Field(str, choices=ACTIVATIONS),
        "device": Field(str, help="a torch device"),
    },
    "env": {
        "max_episode_steps": Field(int, ge=1, le=MAX_EPISODE_STEPS, nullable=True),
        "kwargs": Field(dict, help="gym.make keyword arguments"),
        "id": Field(str, help="the env: a training profile or gym:<ID>"),
        "task": Field(dict, help="gym:<ID> envs: {attribute: [low, high]}"),
    },
    "evaluation": {
        "n_tasks": Field(int, ge=1, le=10**6, nullable=True),
        "threshold": Field(float, nullable=True),
        "max_episode_steps": Field(int, ge=1, le=MAX_EPISODE_STEPS, nullable=True),
        "seed": SEED,
        "deterministic": Field(bool, nullable=True, help="absent: the profile's"),
        "test_set": Field(
            str, nullable=True, help="a named test set of the profile (gym:<ID>: a file)"
        ),
    },
    "checkpoint": {
        "keep_models": Field(int, ge=0, le=10**6, help="0 keeps all"),
        "save_replay_buffer": Field(bool),
    },
    "logging": {"tensorboard": Field(bool)},
}

#: The numeric arguments of ``spalp train`` / :func:`spalp.rl.train.train`.
TRAIN_ARGS: dict[str, Field] = {
    "steps": STEPS,
    "eval_every": Field(int, ge=1, le=MAX_STEPS, help="env steps between evaluations"),
    "n_envs": N_ENVS,
    "seed": SEED,
    "reward_bound": REWARD_BOUND,
    "n_tasks": SCHEMA["evaluation"]["n_tasks"],
}


def config_source(source: str | os.PathLike[str] | Mapping[str, Any] | None) -> str:
    """Where a config came from, in words: ``config file x.toml``, ``training config``."""
    if source is None:
        return "no config"
    return "training config" if isinstance(source, Mapping) else f"config file {Path(source)}"


def check_student_sections(user: Mapping[str, Any], algo: str, *, where: str) -> None:
    """``ValueError`` for a learner's section (``[sac]``, ``[ppo]``) in a run of another one.

    Both sections resolve to defaults in every run, but settings given for a student the run
    does not train would silently do nothing.
    """
    for section in ALGOS:
        if section != algo and section in user:
            raise ValueError(
                f"{where}: [{section}] sets the {section} student, but this run trains {algo} "
                f"(--algo); remove the [{section}] section or train with --algo {section}"
            )


def check_teacher_sections(user: Mapping[str, Any], teacher: str, *, where: str) -> None:
    """``ValueError`` for a ``[teacher.<name>]`` table of a teacher the run does not train.

    Its options would silently do nothing (and ``run.json`` would record them).
    """
    from spalp.teachers import get_class

    trained = get_class(teacher).name
    for key, value in user.get("teacher", {}).items():
        if not isinstance(value, Mapping):
            continue
        try:
            named = get_class(key).name  # an alias names its teacher
        except ValueError:
            named = None
        if named != trained:
            raise ValueError(
                f"{where}: [teacher.{key}] sets options of the {key} teacher, but this run trains "
                f"{trained} (--teacher); remove the section, rename it [teacher.{trained}], or "
                f"train with --teacher {key}"
            )


def load_config(source: str | os.PathLike[str] | Mapping[str, Any] | None) -> dict[str, Any]:
    """Read and validate a config (file path or mapping); returns the user's sections only."""
    if source is None:
        return {}
    if isinstance(source, Mapping):
        data = copy.deepcopy(dict(source))
        where = "training config"
    else:
        path = Path(source)
        data = read_config_file(path)  # says what is wrong with a missing file or a directory
        where = config_source(path)
    validate_config(data, where=where)
    return data


def validate_config(data: Mapping[str, Any], *, where: str = "config") -> None:
    """Raise ``ValueError`` on unknown sections / keys or bad values (:data:`SCHEMA`)."""
    for section, values in data.items():
        if section not in DEFAULTS:
            raise ValueError(
                f"{where}: unknown section [{section}]; allowed: {', '.join(DEFAULTS)}"
            )
        if not isinstance(values, Mapping):
            raise ValueError(f"{where}: [{section}] must be a table / mapping, got {values!r}")
        if section != "teacher":  # the teacher's constructor checks its options
            check_table(values, SCHEMA[section], where=where, section=section, fill=False)


def resolve_config(
    profile_sac: Mapping[str, Any],
    user: Mapping[str, Any] | None = None,
    profile_ppo: Mapping[str, Any] | None = None,
) -> dict[str, dict[str, Any]]:
    """Defaults, then the profile's SAC (and PPO) overrides, then the user's config: a complete
    config."""
    cfg = copy.deepcopy(DEFAULTS)
    cfg["sac"].update(copy.deepcopy(dict(profile_sac)))
    cfg["ppo"].update(copy.deepcopy(dict(profile_ppo or {})))
    for section, values in (user or {}).items():
        cfg[section].update(copy.deepcopy(dict(values)))
    validate_config(cfg, where="resolved config")
    return cfg
