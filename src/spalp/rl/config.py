"""The ``spalp train`` configuration: schema, defaults, file loading and validation.

A config file (TOML, YAML or JSON, chosen by its suffix) has up to six sections, each optional;
unknown sections or keys are a ``ValueError`` naming the allowed ones::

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

    [teacher]             # constructor options of the teacher (see spalp.teachers)
    fit_rate = 250        # options here go to whichever teacher is trained ...
    [teacher.spalp]       # ... options in [teacher.<name>] only to that teacher
    reward_bound = -0.1

    [env]
    max_episode_steps = 2000  # None / absent: the registered limit
    kwargs = {}           # gym.make keyword arguments

    [evaluation]
    n_tasks = 50          # evaluate the first n tasks of the test set (of each, if several)
    threshold = 230.0     # "mastered" when the return is above it (default: the profile's)
    max_episode_steps = 2000  # test episode limit (default: the training env's)
    seed = 0              # test episode i is reset with seed + i (and seeds stochastic actions)
    deterministic = true  # mean actions (default: the profile's; ball catching samples actions)

    [checkpoint]
    keep_models = 2       # model files kept (the newest); 0 keeps all. Teacher states are all kept
    save_replay_buffer = false

    [logging]
    tensorboard = true    # TensorBoard event files in RUN_DIR/tb (else SB3 CSV logs there)

Defaults are in :data:`SAC_DEFAULTS` (the reference SAC settings for the walker) and
:data:`DEFAULTS`; a :class:`~spalp.rl.profiles.TrainingProfile` may override them per env.
"""

from __future__ import annotations

import copy
import json
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

__all__ = ["DEFAULTS", "SAC_DEFAULTS", "load_config", "resolve_config"]

#: SAC settings: the closest SB3 equivalents of the ALP-GMM paper's Spinning Up SAC
#: (shared/reference/stump-tracks.md).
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

DEFAULTS: dict[str, dict[str, Any]] = {
    "sac": SAC_DEFAULTS,
    "teacher": {},
    "env": {"max_episode_steps": None, "kwargs": {}},
    "evaluation": {
        "n_tasks": None,
        "threshold": None,
        "max_episode_steps": None,
        "seed": 0,
        "deterministic": None,
    },
    "checkpoint": {"keep_models": 2, "save_replay_buffer": False},
    "logging": {"tensorboard": True},
}

ACTIVATIONS = ("relu", "tanh", "elu", "leaky_relu")


# ---------------------------------------------------------------------- validators
def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_real(v: Any) -> bool:
    return (isinstance(v, int | float) and not isinstance(v, bool)) and math.isfinite(v)


def _pos_real(v: Any) -> bool:
    return _is_real(v) and v > 0


def _pos_int(v: Any) -> bool:
    return _is_int(v) and v > 0


def _nonneg_int(v: Any) -> bool:
    return _is_int(v) and v >= 0


def _optional(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda v: v is None or check(v)


_SCHEMA: dict[str, dict[str, tuple[Callable[[Any], bool], str]]] = {
    "sac": {
        "learning_rate": (_pos_real, "a positive number"),
        "buffer_size": (_pos_int, "a positive integer"),
        "batch_size": (_pos_int, "a positive integer"),
        "gamma": (lambda v: _is_real(v) and 0 <= v <= 1, "a number in [0, 1]"),
        "tau": (lambda v: _is_real(v) and 0 < v <= 1, "a number in (0, 1]"),
        "ent_coef": (lambda v: _pos_real(v) or v == "auto", "a positive number or 'auto'"),
        "learning_starts": (_nonneg_int, "a non-negative integer"),
        "train_freq": (_pos_int, "a positive integer (vec-env steps)"),
        "gradient_steps": (lambda v: _pos_int(v) or v == "auto", "a positive integer or 'auto'"),
        "net_arch": (
            lambda v: isinstance(v, list) and len(v) > 0 and all(_pos_int(x) for x in v),
            "a non-empty list of positive integers",
        ),
        "activation": (lambda v: v in ACTIVATIONS, f"one of {ACTIVATIONS}"),
        "device": (lambda v: isinstance(v, str) and v != "", "a torch device string"),
    },
    "env": {
        "max_episode_steps": (_optional(_pos_int), "a positive integer or absent"),
        "kwargs": (lambda v: isinstance(v, dict), "a table / mapping"),
    },
    "evaluation": {
        "n_tasks": (_optional(_pos_int), "a positive integer or absent"),
        "threshold": (_optional(_is_real), "a number or absent"),
        "max_episode_steps": (_optional(_pos_int), "a positive integer or absent"),
        "seed": (_nonneg_int, "a non-negative integer"),
        "deterministic": (
            lambda v: v is None or isinstance(v, bool), "true, false or absent (the profile's)"
        ),
    },
    "checkpoint": {
        "keep_models": (_nonneg_int, "a non-negative integer (0 keeps all)"),
        "save_replay_buffer": (lambda v: isinstance(v, bool), "true or false"),
    },
    "logging": {"tensorboard": (lambda v: isinstance(v, bool), "true or false")},
}


def _read(path: Path) -> dict[str, Any]:
    suffix = path.suffix.lower()
    text = path.read_text(encoding="utf-8")
    if suffix == ".toml":
        import tomllib

        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"config file {path} is not valid TOML: {exc}") from exc
    elif suffix in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError as exc:
            raise ValueError(f"reading {path} needs PyYAML; use a .toml or .json config") from exc
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ValueError(f"config file {path} is not valid YAML: {exc}") from exc
    elif suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"config file {path} is not valid JSON: {exc}") from exc
    else:
        raise ValueError(
            f"config file {path}: unknown format {suffix!r}; use .toml, .yaml or .json"
        )
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"config file {path} must hold a table / mapping at the top level")
    return data


def load_config(source: str | os.PathLike[str] | Mapping[str, Any] | None) -> dict[str, Any]:
    """Read and validate a config (file path or mapping); returns the user's sections only."""
    if source is None:
        return {}
    if isinstance(source, Mapping):
        data = copy.deepcopy(dict(source))
        where = "config"
    else:
        path = Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"config file {path} does not exist")
        data = _read(path)
        where = f"config file {path}"
    validate_config(data, where=where)
    return data


def validate_config(data: Mapping[str, Any], *, where: str = "config") -> None:
    """Raise ``ValueError`` on unknown sections / keys or badly typed values."""
    for section, values in data.items():
        if section not in DEFAULTS:
            raise ValueError(
                f"{where}: unknown section [{section}]; allowed: {', '.join(DEFAULTS)}"
            )
        if not isinstance(values, Mapping):
            raise ValueError(f"{where}: [{section}] must be a table / mapping, got {values!r}")
        if section == "teacher":
            continue  # checked by the teacher's constructor
        schema = _SCHEMA[section]
        for key, value in values.items():
            if key not in schema:
                raise ValueError(
                    f"{where}: unknown key {key!r} in [{section}]; allowed: {', '.join(schema)}"
                )
            check, expected = schema[key]
            if not check(value):
                raise ValueError(f"{where}: [{section}] {key} must be {expected}, got {value!r}")


def resolve_config(
    profile_sac: Mapping[str, Any], user: Mapping[str, Any] | None = None
) -> dict[str, dict[str, Any]]:
    """Defaults, then the profile's SAC overrides, then the user's config: a complete config."""
    cfg = copy.deepcopy(DEFAULTS)
    cfg["sac"].update(copy.deepcopy(dict(profile_sac)))
    for section, values in (user or {}).items():
        cfg[section].update(copy.deepcopy(dict(values)))
    validate_config(cfg, where="resolved config")
    return cfg
