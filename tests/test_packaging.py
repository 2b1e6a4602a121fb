"""What a release ships: the license, the changelog, the version, ``py.typed`` in the wheel.

``make dist`` builds and checks the release files (``python -m build``, ``twine check``); the
last test builds them here too, from a copy of the sources, when ``build`` is installed (the
``release`` extra, part of ``make test``).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from datetime import date
from fnmatch import fnmatch
from pathlib import Path

import pytest

import spalp

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PROJECT = PYPROJECT["project"]
#: Keep a Changelog's kinds of change, the only ``###`` headings of a version.
KINDS = {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}
_VERSION_HEADING = re.compile(r"## \[(\d+\.\d+\.\d+)\] - (\d{4}-\d{2}-\d{2})")


def test_license_is_mit_and_declared() -> None:
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("MIT License\n")
    assert re.search(r"^Copyright \(c\) 20\d\d the spalp authors$", text, flags=re.M)
    assert 'THE SOFTWARE IS PROVIDED "AS IS"' in text
    assert PROJECT["license"] == "MIT" and PROJECT["license-files"] == ["LICENSE"]


def test_version_is_one_number() -> None:
    assert spalp.__version__ == PROJECT["version"]
    assert re.fullmatch(r"\d+\.\d+\.\d+", PROJECT["version"])


def changelog_versions(text: str) -> list[tuple[str, str]]:
    """``(version, date)`` of each release heading of a Keep a Changelog file, top first.

    Raises ``ValueError`` naming the line for a ``##`` heading that is neither ``[Unreleased]``
    nor ``[X.Y.Z] - YYYY-MM-DD``, a ``###`` heading that is not one of :data:`KINDS`, a date
    that does not exist, and a version or date not below the one above it.
    """
    found: list[tuple[str, str]] = []
    for number, line in enumerate(text.splitlines(), 1):
        where = f"CHANGELOG.md:{number}"
        if line.startswith("### ") and line[4:].strip() not in KINDS:
            raise ValueError(f"{where}: {line!r} is not one of {sorted(KINDS)}")
        if not line.startswith("## ") or line == "## [Unreleased]":
            continue
        match = _VERSION_HEADING.fullmatch(line)
        if not match:
            raise ValueError(f"{where}: {line!r} is not '## [X.Y.Z] - YYYY-MM-DD'")
        date.fromisoformat(match[2])
        if found:
            above = tuple(int(x) for x in found[-1][0].split("."))
            if tuple(int(x) for x in match[1].split(".")) >= above or match[2] > found[-1][1]:
                raise ValueError(f"{where}: {match[1]} is not older than {found[-1][0]}")
        found.append((match[1], match[2]))
    return found


def test_changelog_keeps_a_changelog_with_this_version() -> None:
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert text.startswith("# Changelog\n")
    assert "[Keep a Changelog](https://keepachangelog.com/" in text
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    assert headings[0] == "## [Unreleased]", "the newest changes go first, under [Unreleased]"
    versions = changelog_versions(text)
    assert PROJECT["version"] in [v for v, _ in versions]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("## [0.2.0] - 2026-01-01\n## [0.3.0] - 2026-02-01\n", "0.3.0 is not older than 0.2.0"),
        ("## 0.1.0\n", "is not '## [X.Y.Z] - YYYY-MM-DD'"),
        ("## [0.1.0] - 2026-02-30\n", "day is out of range"),
        ("## [0.1.0] - 2026-01-01\n### New\n", "is not one of"),
    ],
)
def test_changelog_check_refuses_what_keep_a_changelog_does_not_allow(
    text: str, message: str
) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        changelog_versions(text)


def test_py_typed_is_package_data() -> None:
    assert (ROOT / "src" / "spalp" / "py.typed").is_file()
    patterns = PYPROJECT["tool"]["setuptools"]["package-data"]["spalp"]
    assert any(fnmatch("py.typed", p) for p in patterns)


def _copy_sources(dest: Path) -> Path:
    """The files ``python -m build`` reads, copied to ``dest`` (the checkout stays untouched)."""
    for name in ("pyproject.toml", "README.md", "LICENSE", "CHANGELOG.md", "MANIFEST.in"):
        shutil.copy2(ROOT / name, dest / name)
    shutil.copytree(ROOT / "requirements", dest / "requirements")
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc")
    shutil.copytree(ROOT / "src", dest / "src", ignore=ignore)
    return dest


@pytest.mark.slow
def test_the_release_files_ship_the_license_changelog_and_py_typed(tmp_path: Path) -> None:
    pytest.importorskip("build", reason="the release extra (build) is not installed")
    src = _copy_sources(tmp_path)
    done = subprocess.run(
        [sys.executable, "-m", "build", "--no-isolation", "--outdir", str(tmp_path / "dist")],
        cwd=src, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    version = PROJECT["version"]
    wheel = zipfile.ZipFile(tmp_path / "dist" / f"spalp_rl-{version}-py3-none-any.whl")
    names = set(wheel.namelist())
    assert {"spalp/py.typed", f"spalp_rl-{version}.dist-info/licenses/LICENSE"} <= names
    assert "spalp/envs/assets/ball_catching.xml" in names
    metadata = wheel.read(f"spalp_rl-{version}.dist-info/METADATA").decode()
    assert "License-Expression: MIT" in metadata and "Typing :: Typed" in metadata
    with tarfile.open(tmp_path / "dist" / f"spalp_rl-{version}.tar.gz") as sdist:
        members = {name.split("/", 1)[1] for name in sdist.getnames() if "/" in name}
    assert {"LICENSE", "CHANGELOG.md", "requirements/test.txt", "src/spalp/py.typed"} <= members
    twine = shutil.which("twine", path=str(Path(sys.executable).parent))
    if twine:
        files = sorted(str(p) for p in (tmp_path / "dist").iterdir())
        checked = subprocess.run([twine, "check", "--strict", *files], capture_output=True,
                                 text=True, timeout=120)  # fmt: skip
        assert checked.returncode == 0, checked.stdout + checked.stderr
