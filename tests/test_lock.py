"""The committed locks agree with pyproject.toml, with each other, with the README, and (under
``make test``) with what is installed."""

from __future__ import annotations

import os
import re
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
LOCKS = {"demo": ROOT / "requirements" / "demo.txt", "test": ROOT / "requirements" / "test.txt"}
EXTRAS = {
    "demo": ("plot", "progress", "results", "dev"),
    "test": ("all", "ray", "syllabus", "dev", "jax", "docs", "release", "wandb"),
}


def read_lock(path: Path) -> dict[str, str]:
    """``{canonical name: version}`` of a lock file; every non-comment line is ``name==version``."""
    pins: dict[str, str] = {}
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        match = re.fullmatch(r"([A-Za-z0-9_.\-]+)==([A-Za-z0-9_.!]+)", line)
        assert match, f"{path.name}:{number}: {line!r} is not a name==version line"
        name = canonicalize_name(match[1])
        assert name not in pins, f"{path.name}:{number}: {name} is pinned twice"
        pins[name] = match[2]
    return pins


def requirements(extras: tuple[str, ...]) -> list[Requirement]:
    """The project's requirements for ``extras``, self-references (``spalp-rl[...]``) expanded."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    optional = project["optional-dependencies"]
    found, todo, seen = [Requirement(r) for r in project["dependencies"]], list(extras), set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for text in optional[extra]:
            req = Requirement(text)
            if canonicalize_name(req.name) == canonicalize_name(project["name"]):
                todo.extend(req.extras)
            else:
                found.append(req)
    return found


@pytest.mark.parametrize("which", sorted(LOCKS))
def test_lock_satisfies_every_range_of_pyproject(which: str) -> None:
    pins = read_lock(LOCKS[which])
    for req in requirements(EXTRAS[which]):
        name = canonicalize_name(req.name)
        assert name in pins, f"{LOCKS[which].name} pins no {req.name} (run make lock)"
        assert req.specifier.contains(pins[name], prereleases=True), (
            f"{LOCKS[which].name} pins {name}=={pins[name]}, outside pyproject's {req}"
        )


def test_demo_lock_is_the_test_lock_restricted() -> None:
    demo, full = read_lock(LOCKS["demo"]), read_lock(LOCKS["test"])
    assert {name: full.get(name) for name in demo} == demo
    assert full["torch"] == "2.13.0"  # the CPU build on the project machines' disk
    assert {"pip", "setuptools"} <= set(demo)  # the installer and build backend are pinned too


def test_readme_names_the_locked_versions() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    line = re.search(r"Tested versions \(the lock\):(.*?)\.\n", text, flags=re.S)
    assert line, "README.md should list the tested versions"
    words = line[1].replace("\n", " ")
    named = dict(re.findall(r"(?:^|[ ,])([A-Za-z][\w\-]*) (\d[\w.]*)", words))
    pins = read_lock(LOCKS["test"])
    assert {"numpy", "torch", "ray", "gymnasium", "stable-baselines3", "mujoco"} <= set(named)
    for name, version in named.items():
        if name != "Python":
            assert pins[name] == version, f"README says {name} {version}, the lock {pins[name]}"


@pytest.mark.skipif("SPALP_LOCK" not in os.environ, reason="make test sets SPALP_LOCK")
def test_installed_versions_are_the_locks() -> None:
    """Under ``make test``: every pinned distribution is installed at its pin (PEP 440)."""
    pins = read_lock(ROOT / os.environ["SPALP_LOCK"])
    wrong = {}
    for name, version in pins.items():
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            installed = None
        if installed is None or not SpecifierSet(f"=={version}").contains(installed):
            wrong[name] = (version, installed)
    assert not wrong, f"installed versions differ from the lock (pin, installed): {wrong}"
