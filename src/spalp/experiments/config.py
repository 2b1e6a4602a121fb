"""Config files (TOML, YAML or JSON) describing a toy run or a sweep.

Two schemas live here:

- the **sweep** config of ``spalp sweep`` (:func:`sweep_config`, :data:`SWEEP_KEYS`): runs of any
  kind (toy, stump-tracks, ball-catching) as a grid of env options x teachers x seeds, see
  ``docs/sweeps.md``;
- the **toy** config of ``spalp toy`` (:func:`merge_toy_config`, :func:`toy_specs`).

A toy config uses the command-line names (``teacher``, ``reward_bound``, ``dims``, ``cubes``,
``growth``, ``transfer``, ``unlock``, ``episodes``, ``seeds``, ``out``, ``jobs``) plus
optional tables ``env_options`` (extra :class:`~spalp.envs.HypercubeEnv` keywords) and
``teacher_options`` (extra teacher keywords). ``teacher`` and ``reward_bound`` may be lists: the
sweep is their product.
Command-line flags override the file.
"""

from __future__ import annotations

import copy
import itertools
import json
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spalp.envs.hypercube import HypercubeEnv
from spalp.experiments.runs import RunSpec
from spalp.experiments.sweep import teacher_label
from spalp.teachers import get_class

__all__ = [
    "SWEEP_KEYS",
    "TOY_KEYS",
    "SweepConfig",
    "expand_grid",
    "load_config",
    "load_sweep_config",
    "sweep_config",
    "toy_specs",
]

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


# ---------------------------------------------------------------------- the sweep schema
#: Top-level keys of a sweep config and what they hold.
SWEEP_KEYS = {
    "kind": "run kind: 'toy', 'stump-tracks' or 'ball-catching' (required)",
    "name": "environment label prefix (default: toy 'd2-linear-notl'-style, RL the kind)",
    "length": "episodes per run (toy, default 40000) or env steps per run (RL, required)",
    "seeds": "list of non-negative integer seeds (default [0, 1, 2])",
    "env": "table of environment options; a list value is a grid axis",
    "teachers": "list of teacher names or tables {name, label?, options...}; lists are grid axes",
    "train": "RL only: eval_every, n_envs, vec_env and config (training config sections)",
    "resources": "per run: cpus (default 1), gpus (default 0)",
    "out": "sweep directory (--out overrides)",
    "jobs": "local backend: worker processes; ray: CPUs of a local instance (--jobs overrides)",
    "backend": "'local' or 'ray' (--backend overrides)",
    "ray": "table: address, transfer ('return' or 'shared'), temp_dir",
}
RAY_KEYS = ("address", "transfer", "temp_dir")
TRAIN_KEYS = ("eval_every", "n_envs", "vec_env", "config")
#: Environment options that the default toy label already shows.
_TOY_LABEL_KEYS = ("dims", "growth", "transfer", "unlock")


@dataclass
class SweepConfig:
    """A validated sweep config: its runs and how to run them (see :func:`sweep_config`)."""

    specs: list[RunSpec]
    out: str | None = None
    jobs: int | None = None
    backend: str = "local"
    resources: dict[str, float] = field(default_factory=lambda: {"cpus": 1.0, "gpus": 0.0})
    ray: dict[str, Any] = field(default_factory=dict)


def expand_grid(table: dict[str, Any], where: str) -> list[tuple[dict[str, Any], list[str]]]:
    """Product of the list values of ``table``: ``[(point, names of the varied keys)]``.

    A list is a grid axis; to pass one list as a value, wrap it in another list
    (``reward_range = [[0, 1]]``). An empty list is an error (it would make an empty grid).
    """
    if not isinstance(table, dict):
        raise ValueError(f"{where} must be a table / mapping, got {table!r}")
    keys = list(table)
    axes = []
    for key in keys:
        values = table[key]
        if isinstance(values, list | tuple):
            if not values:
                raise ValueError(f"{where}: {key} is an empty list (a grid axis needs values)")
            axes.append(list(values))
        else:
            axes.append([values])
    varied = [k for k, a in zip(keys, axes, strict=True) if len(a) > 1]
    return [(dict(zip(keys, combo, strict=True)), varied) for combo in itertools.product(*axes)]


def _fmt(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def load_sweep_config(path: str | Path) -> SweepConfig:
    """Read a sweep config file (TOML / YAML / JSON) and validate it (:func:`sweep_config`)."""
    return sweep_config(load_config(path), where=f"sweep config {path}")


def sweep_config(data: dict[str, Any], *, where: str = "sweep config") -> SweepConfig:
    """Validate a sweep config mapping and expand it into its runs.

    Raises ``ValueError`` naming the key and what is allowed on unknown keys, wrong types, bad
    env or teacher options (the toy env and the teachers are built once to check them), and
    runs whose labels collide.
    """
    from spalp.experiments.rl_runs import RL_KINDS

    if not isinstance(data, dict):
        raise ValueError(f"{where} must be a table / mapping at the top level")
    unknown = set(data) - set(SWEEP_KEYS)
    if unknown:
        raise ValueError(
            f"{where}: unknown key(s) {', '.join(sorted(unknown))}; allowed: "
            + "; ".join(f"{k} ({v})" for k, v in SWEEP_KEYS.items())
        )
    kinds = ("toy", *RL_KINDS)
    kind = data.get("kind")
    if kind not in kinds:
        raise ValueError(f"{where}: kind must be one of {', '.join(kinds)}, got {kind!r}")
    toy = kind == "toy"

    length = data.get("length", 40_000 if toy else None)
    if isinstance(length, bool) or not isinstance(length, int) or length < 1:
        unit = "episodes" if toy else "env steps"
        raise ValueError(
            f"{where}: length ({unit} per run) must be an integer >= 1, got {length!r}"
        )
    seeds = data.get("seeds", [0, 1, 2])
    if (
        not isinstance(seeds, list)
        or not seeds
        or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds)
    ):
        raise ValueError(f"{where}: seeds must be a non-empty list of integers >= 0, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{where}: seeds has repeated values: {seeds!r}")
    name = data.get("name")
    if name is not None and (not isinstance(name, str) or not name):
        raise ValueError(f"{where}: name must be a non-empty string, got {name!r}")

    train = data.get("train", {})
    if not isinstance(train, dict):
        raise ValueError(f"{where}: [train] must be a table, got {train!r}")
    if toy and train:
        raise ValueError(f"{where}: [train] applies to RL kinds only, not to kind = 'toy'")
    bad = set(train) - set(TRAIN_KEYS)
    if bad:
        raise ValueError(
            f"{where}: unknown key(s) {', '.join(sorted(bad))} in [train]; allowed: "
            f"{', '.join(TRAIN_KEYS)}"
        )

    envs = _env_points(data.get("env", {}), toy, name or ("" if toy else kind), where)
    teachers = _teacher_points(data.get("teachers"), where)
    specs = []
    for (env, env_label), (tname, options, tlabel), seed in itertools.product(
        envs, teachers, seeds
    ):
        specs.append(
            RunSpec(
                kind=kind,
                env=copy.deepcopy(env),
                teacher={"name": tname, "options": copy.deepcopy(options)},
                seed=int(seed),
                episodes=int(length),
                labels={"env": env_label, "teacher": tlabel},
                options=copy.deepcopy(train),
            )
        )
    paths = [s.relpath for s in specs]
    dupes = sorted({str(p) for p in paths if paths.count(p) > 1})
    if dupes:
        raise ValueError(
            f"{where}: several runs get the same directory {dupes[:3]}: give the teachers or "
            "the environment distinct labels (teacher 'label', top-level 'name')"
        )
    if toy:
        try:
            check_specs(specs)
        except TypeError as exc:  # bad teacher keywords
            raise ValueError(f"{where}: {exc}") from None
    else:
        from spalp.experiments.rl_runs import check_rl_spec

        seen = set()
        for spec in specs:
            key = json.dumps([spec.env, spec.teacher], sort_keys=True, default=str)
            if key not in seen:
                seen.add(key)
                check_rl_spec(spec)

    from spalp.experiments.sweep import BACKENDS, _check_resources

    backend = data.get("backend", "local")
    if backend not in BACKENDS:
        raise ValueError(f"{where}: backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    try:
        resources = _check_resources(data.get("resources", {}))
    except (ValueError, AttributeError) as exc:
        raise ValueError(f"{where}: [resources]: {exc}") from None
    ray = data.get("ray", {})
    if not isinstance(ray, dict) or set(ray) - set(RAY_KEYS):
        raise ValueError(f"{where}: [ray] must be a table with keys among {', '.join(RAY_KEYS)}")
    jobs = data.get("jobs")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"{where}: jobs must be an integer >= 1, got {jobs!r}")
    out = data.get("out")
    if out is not None and not isinstance(out, str):
        raise ValueError(f"{where}: out must be a path string, got {out!r}")
    return SweepConfig(
        specs=specs, out=out, jobs=jobs, backend=backend, resources=resources, ray=dict(ray)
    )


def _env_points(
    table: Any, toy: bool, name: str, where: str
) -> list[tuple[dict[str, Any], str]]:
    points = []
    for env, varied in expand_grid(table, f"{where}: [env]"):
        if toy:
            env = {**env}
            dims = env.get("dims", 2)
            env.setdefault("dims", dims)
            if "cubes_per_dim" not in env and isinstance(dims, int):
                env["cubes_per_dim"] = {2: 10, 3: 5}.get(dims, 10)
            try:
                HypercubeEnv(**env)  # validates the options before any run starts
            except TypeError as exc:
                raise ValueError(f"{where}: bad toy [env] option: {exc}") from None
            shown: tuple[str, ...] = ()
            label = name
            if not name:
                label = f"d{env['dims']}-{env.get('growth', 'linear')}-"
                label += "tl" if env.get("transfer", False) else "notl"
                if env.get("unlock", "face") != "face":
                    label += f"-{env['unlock']}"
                shown = _TOY_LABEL_KEYS
        else:
            label = name
            shown = ()
        extra = [f"{k}{_fmt(env[k])}" for k in varied if k not in shown]
        points.append((env, "-".join([label, *extra]) if extra else label))
    return points


def _teacher_points(entries: Any, where: str) -> list[tuple[str, dict[str, Any], str]]:
    if entries is None:
        entries = ["random", "alp-gmm", "spalp"]
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"{where}: teachers must be a non-empty list of names or tables")
    points = []
    for i, entry in enumerate(entries):
        entry = {"name": entry} if isinstance(entry, str) else entry
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise ValueError(
                f"{where}: teachers[{i}] must be a teacher name or a table with a 'name' "
                f"(and options), got {entry!r}"
            )
        options = {k: v for k, v in entry.items() if k not in ("name", "label")}
        cls = get_class(entry["name"])  # ValueError naming the teachers
        label = entry.get("label")
        if label is not None and (not isinstance(label, str) or not label):
            raise ValueError(f"{where}: teachers[{i}] label must be a non-empty string")
        for point, varied in expand_grid(options, f"{where}: teachers[{i}]"):
            if label is None:
                parts = []
                if "reward_bound" in point and isinstance(point["reward_bound"], int | float):
                    parts.append(f"rb={float(point['reward_bound']):g}")
                parts += [f"{k}={_fmt(point[k])}" for k in varied if k != "reward_bound"]
                tlabel = f"{cls.name}({','.join(parts)})" if parts else cls.name
            else:
                extra = [f"{k}={_fmt(point[k])}" for k in varied]
                tlabel = f"{label}({','.join(extra)})" if extra else label
            points.append((cls.name, point, tlabel))
    return points
