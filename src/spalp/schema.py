"""The one schema layer that validates every value a user gives spalp, and config-file reading.

Every key that a user can set, in a config file or with a flag, is a :class:`Field` in a
declarative table (key -> type, bounds or choices, default, one value or a list).
:func:`check_value` and :func:`check_table` are the only validators: they reject bools where a
number is wanted, floats where an integer is wanted, strings where a boolean is wanted, empty
lists, repeated list values, non-finite and out-of-range numbers (each count has a maximum), and
unknown keys; each error names the key, where it came from (the config file, or the ``--flag``)
and what is allowed. :func:`flag_type` turns a field into an ``argparse`` type, so command-line
flags get the same checks. :func:`load_config` reads TOML / YAML / JSON files.

The tables built on it: the toy, sweep and Table 1 configs in :mod:`spalp.experiments.config`
and :mod:`spalp.experiments.table1`, the ``spalp train`` config in :mod:`spalp.rl.config`. This
module imports nothing of spalp, so every layer may use it.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import numbers
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

__all__ = [
    "EPISODES",
    "JOBS",
    "MAX_ENVS",
    "MAX_EPISODES",
    "MAX_JOBS",
    "MAX_SEED",
    "MAX_STEPS",
    "N_ENVS",
    "OUT",
    "REWARD_BOUND",
    "SEED",
    "SEEDS",
    "STEPS",
    "Field",
    "check_int",
    "check_table",
    "check_value",
    "flag_type",
    "key_name",
    "load_config",
    "unknown_keys_error",
]

#: Most episodes of one toy run (about an hour of one core at a few microseconds an episode).
MAX_EPISODES = 10**8
#: Most env steps of one RL run.
MAX_STEPS = 10**10
#: Largest seed (NumPy, Python and torch all take seeds below 2**32).
MAX_SEED = 2**32 - 1
#: Most worker processes / CPUs of a local Ray instance.
MAX_JOBS = 4096
#: Most env workers of one RL run.
MAX_ENVS = 1024


# ---------------------------------------------------------------------- the schema layer
def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_finite(v: Any) -> bool:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:  # an integer too large for a float
        return False


#: Python type of a field -> (check, what it is called in errors).
_TYPES: dict[type, tuple[Callable[[Any], bool], str]] = {
    int: (_is_int, "an integer"),
    float: (_is_finite, "a finite number"),
    bool: (lambda v: isinstance(v, bool), "true or false"),
    str: (lambda v: isinstance(v, str) and v != "", "a non-empty string"),
    dict: (lambda v: isinstance(v, Mapping), "a table / mapping"),
    list: (lambda v: _is_list(v) and len(v) > 0, "a non-empty list"),
}
#: How many values a field takes.
_MANY = ("one", "list", "one-or-list")


def _is_list(v: Any) -> bool:
    return isinstance(v, Sequence) and not isinstance(v, str | bytes)


def _g(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


@dataclass(frozen=True)
class Field:
    """One config key: its type, its bounds or choices, its default, how many values it takes.

    Parameters
    ----------
    type: ``int`` (bools and floats rejected), ``float`` (finite; ints accepted and kept),
        ``bool`` (only true / false), ``str`` (non-empty), ``dict`` (a table) or ``list``.
    default: the value when the key is absent.
    ge, gt, le, lt: numeric bounds (``int`` fields use ``ge`` / ``le``).
    choices: the allowed values (then ``type`` is the values' type).
    also: literal values allowed besides the type's (e.g. ``("auto",)``).
    nullable: ``None`` (JSON ``null``, YAML ``~``) allowed.
    required: absent is an error.
    many: ``"one"``, ``"list"`` (a non-empty list of values) or ``"one-or-list"`` (a value or a
        non-empty list of them; validated to a list).
    unique: list values must be distinct.
    canonical: maps a valid value to its canonical form, or raises ``ValueError``.
    what: what one value is, in words, for errors (default: said from the type and bounds).
    help: what the key holds (listed in unknown-key errors).
    """

    type: type
    default: Any = None
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    choices: tuple[Any, ...] = ()
    also: tuple[Any, ...] = ()
    nullable: bool = False
    required: bool = False
    many: str = "one"
    unique: bool = False
    canonical: Callable[[Any], Any] | None = None
    what: str = ""
    help: str = ""

    def __post_init__(self) -> None:
        if self.type not in _TYPES or self.many not in _MANY:
            raise ValueError(f"bad Field: type {self.type!r}, many {self.many!r}")

    def describe(self) -> str:
        """What the field allows, as an error message says it."""
        one = self.describe_one()
        distinct = "distinct " if self.unique else ""
        text = {
            "one": one,
            "list": f"a non-empty list of {distinct}values, each {one}",
            "one-or-list": f"{one}, or a non-empty list of {distinct}such values",
        }[self.many]
        return text + (", or null / absent" if self.nullable else "")

    def describe_one(self) -> str:
        """What one value of the field may be."""
        if self.what:
            text = self.what
        elif self.choices:
            text = "one of " + ", ".join(map(str, self.choices))
        elif self.type is int:
            text = self._int_text()
        elif self.type is float:
            text = self._real_text()
        else:
            text = _TYPES[self.type][1]
        return text + "".join(f" or {a!r}" for a in self.also)

    def _int_text(self) -> str:
        lo, hi = self.ge, self.le
        base = {0: "a non-negative integer", 1: "a positive integer"}.get(lo)  # type: ignore[call-overload]
        if base is not None:
            return base if hi is None else f"{base} <= {_g(hi)}"
        if lo is not None and hi is not None:
            return f"an integer in [{_g(lo)}, {_g(hi)}]"
        return "an integer" + (f" >= {_g(lo)}" if lo is not None else "")

    def _real_text(self) -> str:
        low = next(((b, s) for b, s in ((self.gt, "("), (self.ge, "[")) if b is not None), None)
        high = next(((b, s) for b, s in ((self.lt, ")"), (self.le, "]")) if b is not None), None)
        if low and high:
            return f"a number in {low[1]}{_g(low[0])}, {_g(high[0])}{high[1]}"
        if low:
            return f"a number {'>' if low[1] == '(' else '>='} {_g(low[0])}"
        if high:
            return f"a number {'<' if high[1] == ')' else '<='} {_g(high[0])}"
        return "a finite number"

    def admits(self, value: Any) -> bool:
        """Whether one value has the field's type and lies in its bounds / choices."""
        if any(type(value) is type(a) and value == a for a in self.also):
            return True
        if not _TYPES[self.type][0](value):
            return False
        if self.choices:
            return value in self.choices
        if self.type not in (int, float):
            return True
        bounds = (
            (self.ge, lambda b: value >= b),
            (self.gt, lambda b: value > b),
            (self.le, lambda b: value <= b),
            (self.lt, lambda b: value < b),
        )
        return all(b is None or ok(b) for b, ok in bounds)


def check_value(value: Any, spec: Field, name: str) -> Any:
    """``value`` validated against ``spec``; ``ValueError`` saying what ``name`` allows if not.

    ``name`` says which key and where it came from (``"config file a.toml: episodes"``,
    ``"--episodes"``). Integers come back as ``int``, ``"one-or-list"`` values as a list, other
    values unchanged (an ``int`` for a ``float`` field stays an ``int``).
    """
    if value is None and spec.nullable:
        return None
    if spec.many == "one":
        return _check_one(value, spec, name, value)
    items = [value] if spec.many == "one-or-list" and not _is_list(value) else value
    if not _is_list(items) or not items:
        raise ValueError(f"{name} must be {spec.describe()}, got {value!r}")
    out = [_check_one(v, spec, name, value, i) for i, v in enumerate(items)]
    if spec.unique:
        repeated = [v for i, v in enumerate(out) if v in out[:i]]
        if repeated:
            raise ValueError(
                f"{name} has repeated values {repeated!r}: it must be {spec.describe()}, "
                f"got {value!r}"
            )
    return out


def _check_one(value: Any, spec: Field, name: str, whole: Any, index: int | None = None) -> Any:
    if not spec.admits(value):
        item = "" if index is None or not _is_list(whole) else f" (item {index}: {value!r})"
        raise ValueError(f"{name} must be {spec.describe()}, got {whole!r}{item}")
    if _is_int(value):
        value = int(value)
    if spec.canonical is not None:
        try:
            value = spec.canonical(value)
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
    return value


def check_int(name: str, value: Any, *, ge: int = 1, le: int | None = None) -> int:
    """``value`` as an ``int`` if it is an integer (not a bool, not a float) in ``[ge, le]``.

    The one integer check of the library's own arguments (counts, sizes, seeds); raises
    ``ValueError`` saying what ``name`` allows, e.g. ``fit_rate must be a positive integer, got
    0``. numpy integers are accepted.
    """
    return check_value(value, Field(int, ge=ge, le=le), name)


def key_name(where: str, section: str, key: Any) -> str:
    """How errors name ``key`` of ``[section]`` (``""``: the top level) of ``where``."""
    scope = f"[{section}] " if section else ""
    return f"{where}: {scope}{key}" if where else f"{scope}{key}"


def unknown_keys_error(
    where: str, section: str, unknown: Sequence[Any], schema: Mapping[str, Field]
) -> ValueError:
    """The error for keys that ``schema`` lacks, listing the allowed ones."""
    keys = ", ".join(map(repr, unknown))
    scope = f" in [{section}]" if section else ""
    allowed = "; ".join(f"{k} ({f.help})" if f.help else k for k, f in schema.items())
    prefix = f"{where}: " if where else ""
    plural = "s" if len(unknown) > 1 else ""
    return ValueError(f"{prefix}unknown key{plural} {keys}{scope}; allowed: {allowed}")


def check_table(
    data: Any,
    schema: Mapping[str, Field],
    *,
    where: str,
    section: str = "",
    fill: bool = True,
) -> dict[str, Any]:
    """Validate a table: no unknown keys, each value by its field; absent keys get defaults.

    ``fill=False`` leaves absent keys out. Raises ``ValueError`` naming the key and ``where``.
    """
    if not isinstance(data, Mapping):
        scope = f"[{section}]" if section else "the top level"
        raise ValueError(f"{where}: {scope} must be a table / mapping, got {data!r}")
    unknown = [k for k in data if k not in schema]
    if unknown:
        raise unknown_keys_error(where, section, unknown, schema)
    out: dict[str, Any] = {}
    for key, spec in schema.items():
        name = key_name(where, section, key)
        if key in data:
            out[key] = check_value(data[key], spec, name)
        elif spec.required:
            raise ValueError(f"{name} must be {spec.describe()}; it is missing")
        elif fill:
            out[key] = copy.deepcopy(spec.default)
    return out


def flag_type(spec: Field, key: str) -> Callable[[str], Any]:
    """An ``argparse`` type: parses one command-line value and checks it against ``spec``.

    argparse puts the flag in front of the message (``argument --episodes: episodes must be a
    positive integer <= 100000000, got 0``).
    """
    parse: Callable[[str], Any] = {int: int, float: float}.get(spec.type, str)
    one = replace(spec, many="one", nullable=False)

    def convert(text: str) -> Any:
        try:
            value = parse(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{key} must be {one.describe()}, got {text!r}"
            ) from None
        try:
            return check_value(value, one, key)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    convert.__name__ = key
    return convert


# ---------------------------------------------------------------------- shared fields
SEEDS = Field(
    int, default=[0, 1, 2], ge=0, le=MAX_SEED, many="list", unique=True,
    help="distinct seeds >= 0, default [0, 1, 2]",
)  # fmt: skip
SEED = Field(int, default=0, ge=0, le=MAX_SEED, help="seed")
EPISODES = Field(int, default=40_000, ge=1, le=MAX_EPISODES, help="episodes per run")
STEPS = Field(int, ge=1, le=MAX_STEPS, required=True, help="env steps per run")
REWARD_BOUND = Field(float, gt=-1, lt=0, help="SPALP's reward bound r_b")
JOBS = Field(int, ge=1, le=MAX_JOBS, nullable=True, help="worker processes")
N_ENVS = Field(int, default=1, ge=1, le=MAX_ENVS, help="env workers")
OUT = Field(str, nullable=True, help="output directory")
# ---------------------------------------------------------------------- config files
def load_config(path: str | Path) -> dict[str, Any]:
    """Read a TOML / YAML / JSON config file into a dict (by its extension); no validation."""
    path = Path(path)
    if not path.is_file():
        if path.is_dir():
            raise ValueError(f"config file {path} is a directory, not a config file ({_FORMATS})")
        if path.exists():
            raise ValueError(f"config file {path} is not a regular file ({_FORMATS})")
        raise FileNotFoundError(f"config file {path} does not exist")
    suffix = path.suffix.lower()
    reader = _READERS.get(suffix)
    if reader is None:
        raise ValueError(f"config file {path}: unknown format {suffix!r}; use {_FORMATS}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"config file {path} is not UTF-8 text: {exc}") from None
    data = reader(path, text)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"config file {path} must hold a table / mapping at the top level")
    return data


def _read_toml(path: Path, text: str) -> Any:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"config file {path} is not valid TOML: {exc}") from None


def _unique_keys(path: Path, pairs: Sequence[tuple[Any, Any]]) -> dict[Any, Any]:
    """A table of ``pairs``; a key given twice is an error (the second would silently win)."""
    table: dict[Any, Any] = {}
    for key, value in pairs:
        if key in table:
            raise ValueError(f"config file {path}: key {key!r} is given twice in one table")
        table[key] = value
    return table


def _read_json(path: Path, text: str) -> Any:
    try:
        return json.loads(text, object_pairs_hook=lambda pairs: _unique_keys(path, pairs))
    except json.JSONDecodeError as exc:
        raise ValueError(f"config file {path} is not valid JSON: {exc}") from None


def _read_yaml(path: Path, text: str) -> Any:
    try:
        import yaml
    except ImportError:
        raise ValueError(
            f"reading {path} needs PyYAML (pip install pyyaml); or use a .toml or .json config"
        ) from None
    class Loader(yaml.SafeLoader):
        """The safe loader, refusing a key given twice in one mapping."""

    def mapping(loader: Loader, node: Any) -> dict[Any, Any]:
        # The mapping's own keys (a key merged in with << may be overridden: not a repeat).
        own = [(loader.construct_object(k, deep=True), None) for k, _ in node.value
               if k.tag != "tag:yaml.org,2002:merge"]  # fmt: skip
        try:
            _unique_keys(path, own)
        except TypeError:  # an unhashable key: construct_mapping says where
            pass
        return loader.construct_mapping(node, deep=True)

    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    try:
        return yaml.load(text, Loader=Loader)
    except yaml.YAMLError as exc:
        raise ValueError(f"config file {path} is not valid YAML: {exc}") from None


_FORMATS = "a .toml, .yaml, .yml or .json file"
_READERS: dict[str, Callable[[Path, str], Any]] = {
    ".toml": _read_toml,
    ".json": _read_json,
    ".yaml": _read_yaml,
    ".yml": _read_yaml,
}
