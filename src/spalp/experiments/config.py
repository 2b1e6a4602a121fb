"""Config files (TOML, YAML or JSON) describing a toy run or a sweep.

A toy config uses the command-line names (``teacher``, ``reward_bound``, ``dims``, ``cubes``,
``growth``, ``transfer``, ``unlock``, ``episodes``, ``seeds``, ``out``, ``jobs``) plus
optional tables ``env_options`` (extra :class:`~spalp.envs.HypercubeEnv` keywords) and
``teacher_options`` (extra teacher keywords). ``teacher`` and ``reward_bound`` may be lists: the
sweep is their product.
Command-line flags override the file.
"""

from __future__ import annotations

import itertools
import json
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from spalp.envs.hypercube import HypercubeEnv
from spalp.experiments.runs import RunSpec
from spalp.experiments.sweep import teacher_label
from spalp.teachers import get_class

__all__ = ["TOY_KEYS", "load_config", "toy_specs"]

TOY_KEYS = {
    "teacher": ["random", "alp-gmm", "spalp"],
    "reward_bound": [-0.4],
    "dims": 2,
    "cubes": None,  # None: 10 for d = 2, 5 for d = 3 (the paper's), else 10
    "growth": "linear",
    "transfer": False,
    "unlock": "face",
    "episodes": 40_000,
    "seeds": [0, 1, 2],
    "out": None,
    "jobs": None,
    "env_options": {},
    "teacher_options": {},
}


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a TOML / YAML / JSON config file into a dict (by its extension)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file {path} does not exist")
    suffix = path.suffix.lower()
    text = path.read_text(encoding="utf-8")
    try:
        if suffix == ".toml":
            data = tomllib.loads(text)
        elif suffix in (".yaml", ".yml"):
            try:
                import yaml
            except ImportError as exc:
                raise ValueError("YAML configs need PyYAML (pip install pyyaml)") from exc
            data = yaml.safe_load(text) or {}
        elif suffix == ".json":
            data = json.loads(text)
        else:
            raise ValueError(f"config file {path} must end in .toml, .yaml, .yml or .json")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot parse config file {path}: {exc}") from exc
    except Exception as exc:
        if type(exc).__module__.startswith("yaml"):
            raise ValueError(f"cannot parse config file {path}: {exc}") from exc
        raise
    if not isinstance(data, dict):
        raise ValueError(f"config file {path} must hold a table/mapping at the top level")
    return data


def _as_list(value: Any) -> list[Any]:
    return list(value) if isinstance(value, list | tuple) else [value]


def merge_toy_config(file_cfg: dict[str, Any], flags: dict[str, Any]) -> dict[str, Any]:
    """Defaults < config file < command-line flags (flags that are ``None`` are not given)."""
    unknown = set(file_cfg) - set(TOY_KEYS)
    if unknown:
        raise ValueError(
            f"unknown key(s) in toy config: {', '.join(sorted(unknown))}; "
            f"allowed: {', '.join(sorted(TOY_KEYS))}"
        )
    cfg = {**TOY_KEYS, **file_cfg}
    cfg.update({k: v for k, v in flags.items() if v is not None and k in TOY_KEYS})
    return cfg


def toy_specs(cfg: dict[str, Any]) -> list[RunSpec]:
    """The runs of a merged toy config: teachers x reward bounds (SPALP only) x seeds."""
    dims = int(cfg["dims"])
    cubes = cfg["cubes"] if cfg["cubes"] is not None else {2: 10, 3: 5}.get(dims, 10)
    env = {
        "dims": dims,
        "cubes_per_dim": int(cubes),
        "growth": cfg["growth"],
        "transfer": bool(cfg["transfer"]),
        "unlock": cfg["unlock"],
        **dict(cfg["env_options"]),
    }
    HypercubeEnv(**env)  # validates the environment options before any run starts
    episodes = int(cfg["episodes"])
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    seeds = [int(s) for s in _as_list(cfg["seeds"])]
    if not seeds or any(s < 0 for s in seeds):
        raise ValueError(f"seeds must be non-negative integers, got {cfg['seeds']!r}")
    label = f"d{dims}-{env['growth']}-{'tl' if env['transfer'] else 'notl'}"
    if env["unlock"] != "face":
        label += f"-{env['unlock']}"
    specs = []
    for name in _as_list(cfg["teacher"]):
        cls = get_class(name)  # clear error for unknown names
        bounds = _as_list(cfg["reward_bound"]) if cls.name == "spalp" else [None]
        for rb, seed in itertools.product(bounds, seeds):
            options = dict(cfg["teacher_options"]) if cls.name != "random" else {}
            if rb is not None:
                options["reward_bound"] = float(rb)
            specs.append(
                RunSpec(
                    kind="toy",
                    env=env,
                    teacher={"name": cls.name, "options": options},
                    seed=seed,
                    episodes=episodes,
                    labels={"env": label, "teacher": teacher_label(cls.name, options)},
                )
            )
    return specs


def check_specs(specs: Sequence[RunSpec]) -> None:
    """Build each distinct teacher once so bad options fail before the sweep starts."""
    from spalp.experiments.toy import make_toy_teacher

    seen = set()
    for spec in specs:
        key = json.dumps([spec.env, spec.teacher], sort_keys=True)
        if key not in seen:
            seen.add(key)
            make_toy_teacher(spec, HypercubeEnv(**spec.env))
