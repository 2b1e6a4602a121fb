"""Write a lock file (``name==version`` lines) of everything installed in a virtual environment.

Used by ``make lock``: ``python scripts/write_lock.py VENV_PYTHON OUT --extras a,b``. Every
distribution of that environment is pinned, pip and setuptools included; the project itself (an
editable install) is left out. Local version labels are dropped (``torch==2.13.0+cpu`` is written
``torch==2.13.0``), so the lock names what a requirement can ask for; ``tests/test_lock.py``
compares installed versions with the lock by PEP 440, where ``==2.13.0`` admits ``2.13.0+cpu``.
"""

from __future__ import annotations

import argparse
import datetime
import platform
import re
import subprocess
import sys
from pathlib import Path

HEADER = """\
# Lock of spalp's {extras} install set, every package pinned. Written by
# `make lock` (scripts/write_lock.py) from pyproject.toml's ranges, Python {python}, {date}.
# Do not edit by hand. make demo / make test install with it as pip constraints (-c).
"""


def pins(python: str) -> list[str]:
    """``name==version`` of every distribution installed for ``python``, sorted by name."""
    out = subprocess.run(
        [python, "-m", "pip", "freeze", "--all", "--exclude-editable"],
        check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    lines = []
    for line in out.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        match = re.fullmatch(r"([A-Za-z0-9_.\-]+)==([^+\s;]+)(\+\S+)?", line)
        if match is None:
            sys.exit(f"write_lock: cannot pin {line!r} (not a name==version line of pip freeze)")
        lines.append(f"{match[1].lower().replace('_', '-')}=={match[2]}")
    return sorted(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("python", help="the virtual environment's python")
    parser.add_argument("out", type=Path, help="the lock file to write")
    parser.add_argument("--extras", required=True, help="the extras installed, for the header")
    args = parser.parse_args(argv)
    version = subprocess.run(
        [args.python, "-c", "import platform; print(platform.python_version())"],
        check=True, capture_output=True, text=True,
    ).stdout.strip()  # fmt: skip
    header = HEADER.format(
        extras=f"[{args.extras}]", python=version or platform.python_version(),
        date=datetime.date.today().isoformat(),
    )  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(header + "\n".join(pins(args.python)) + "\n", encoding="utf-8")
    print(f"wrote {args.out} ({len(pins(args.python))} pins)")


if __name__ == "__main__":
    main()
