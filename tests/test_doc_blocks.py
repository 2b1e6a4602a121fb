"""Every Python block of README.md and the docs pages runs as written, page by page (#22 item 3).

A page's ```` ```python ```` blocks, concatenated in page order, run as **one script** with the
test environment's Python in an empty temporary folder, headless (:data:`HEADLESS_ENV`) and under
a timeout of :data:`TIMEOUT_S` seconds: one test case per page that has a Python block
(the guide pages in docs/ and its sub-folders such as docs/teachers/; docs/results/ holds reports,
not guides, and is not searched).

The script keeps each block's lines at their line numbers in the page (the lines between blocks are
blank), so a traceback's ``line N`` is line N of the page. Conventions a page may use:

- ``<!-- skip: the reason -->`` on the line right before a block's fence leaves that block out; the
  reason is required. It is for blocks that cannot run here (an extra that cannot be installed
  beside spalp's test environment, a GPU); every other block runs.
- A first line ``# requires: a, b`` names the modules a block needs; the page's case is skipped
  when one of them is not installed (the ``all`` extras of CI have them all).
- A ```` ```text ```` block right after a Python block (blank lines between allowed) is what that
  block prints: the script writes a marker line before each block, and the standard output
  between a block's marker and the next one must equal the text block.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The pages whose Python blocks run: the README and the guide pages (not docs/results/).
PAGES = [
    ROOT / "README.md",
    *sorted(p for p in (ROOT / "docs").rglob("*.md") if "results" not in p.relative_to(ROOT).parts),
]
#: Variables set for every page's script: no display, one OpenMP thread.
HEADLESS_ENV = {
    "MPLBACKEND": "Agg",
    "SDL_VIDEODRIVER": "dummy",
    "MUJOCO_GL": "egl",
    "OMP_NUM_THREADS": "1",
}
#: Seconds one page's script may run.
TIMEOUT_S = 300
#: Written to standard output before each block runs, followed by the block's page line.
MARKER = "\x1edoc-block-line "

#: The script line before each block: the marker, written by the main process only (not where
#: multiprocessing's spawn or forkserver start methods import the script again).
_MARK_LINE = "__name__ == '__main__' and __import__('sys').stdout.write({marker!r} '{line}\\n')"
_FENCE = re.compile(r"```python\s*$")
_SKIP = re.compile(r"^\s*<!--\s*skip:(.*?)-->\s*$")
_REQUIRES = re.compile(r"#\s*requires:\s*(.+)")


@dataclass(frozen=True)
class DocBlock:
    """One ```` ```python ```` block of a page."""

    page: str  #: the page's path relative to the repository root
    line: int  #: 1-based page line of the opening fence
    code: str  #: the block's text, newline-terminated
    output: str | None  #: the ```` ```text ```` block right after it, if any
    skip: str | None  #: the reason of its ``<!-- skip: ... -->`` comment, if any
    needs: tuple[str, ...]  #: the modules of its ``# requires:`` line


def _closing_fence(lines: list[str], start: int, where: str) -> int:
    """Index of the first line from ``start`` on that closes a fenced block."""
    for i in range(start, len(lines)):
        if lines[i].strip() == "```":
            return i
    raise ValueError(f"{where}: the block opened here is never closed")


def _text_after(lines: list[str], end: int) -> str | None:
    """The ```` ```text ```` block following line index ``end`` past blank lines, if any."""
    i = end + 1
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i == len(lines) or lines[i].strip() != "```text":
        return None
    close = _closing_fence(lines, i + 1, f"line {i + 1}")
    return "".join(f"{line}\n" for line in lines[i + 1 : close])


def parse_blocks(text: str, page: str) -> list[DocBlock]:
    """The Python blocks of a Markdown page, in page order.

    Raises ``ValueError`` naming the page and line for a skip comment without a reason, one that
    is not right before a Python block's fence, an indented Python fence (it would not run as
    top-level code) and a block that is never closed.
    """
    lines = text.splitlines()
    blocks: list[DocBlock] = []
    for i, line in enumerate(lines):
        where = f"{page}:{i + 1}"
        skip = _SKIP.search(line)
        if skip:
            if not skip.group(1).strip():
                raise ValueError(f"{where}: a skip comment needs a reason: <!-- skip: why -->")
            if i + 1 == len(lines) or not _FENCE.fullmatch(lines[i + 1]):
                raise ValueError(f"{where}: a skip comment must be right before a ```python fence")
        if not _FENCE.search(line):
            continue
        if not _FENCE.fullmatch(line):
            raise ValueError(f"{where}: a ```python fence must start its line, not be indented")
        end = _closing_fence(lines, i + 1, where)
        code = "".join(f"{c}\n" for c in lines[i + 1 : end])
        first = code.splitlines()[0] if code.strip() else ""
        needs = _REQUIRES.match(first)
        previous = _SKIP.search(lines[i - 1]) if i else None
        blocks.append(
            DocBlock(
                page=page,
                line=i + 1,
                code=code,
                output=_text_after(lines, end),
                skip=previous.group(1).strip() if previous else None,
                needs=tuple(m.strip() for m in needs.group(1).split(",")) if needs else (),
            )
        )
    return blocks


def page_script(blocks: list[DocBlock]) -> str:
    """The blocks not skipped as one script, each at its page lines, a marker on each fence line."""
    lines: list[str] = []
    for block in blocks:
        if block.skip is not None:
            continue
        lines += [""] * (block.line - 1 - len(lines))
        lines.append(_MARK_LINE.format(marker=MARKER, line=block.line))
        lines += block.code.splitlines()
    return "".join(f"{line}\n" for line in lines)


def outputs_by_block(stdout: str) -> dict[int, str]:
    """A page script's standard output, cut at the markers: the text each block printed, by line."""
    printed: dict[int, str] = {}
    for chunk in stdout.split(MARKER)[1:]:
        line, _, text = chunk.partition("\n")
        printed[int(line)] = text
    return printed


def _page_blocks(path: Path) -> list[DocBlock]:
    return parse_blocks(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))


CASES = [path for path in PAGES if _page_blocks(path)]


def test_every_page_is_searched_and_parses() -> None:
    names = {str(p.relative_to(ROOT)) for p in CASES}
    assert {"README.md", "docs/training.md", "docs/teachers/spdl.md"} <= names
    assert not any(name.startswith("docs/results/") for name in names)
    for path in CASES:
        for block in _page_blocks(path):  # skipped blocks too: they must at least parse
            compile(block.code, f"{block.page}:{block.line}", "exec")


@pytest.mark.parametrize(
    ("comment", "message"),
    [
        ("<!-- skip: -->", "needs a reason"),
        ("<!-- skip:    -->", "needs a reason"),
        ("<!-- skip: needs a GPU -->\n", "right before a ```python fence"),
    ],
)
def test_a_skip_comment_needs_a_reason_and_a_block(comment: str, message: str) -> None:
    page = f"# Page\n\n{comment}\n```python\nprint(1)\n```\n"
    with pytest.raises(ValueError, match=re.escape(message)) as info:
        parse_blocks(page, "docs/page.md")
    assert "docs/page.md:3" in str(info.value)


def test_the_script_keeps_page_lines_and_leaves_skipped_blocks_out() -> None:
    page = (
        "Intro\n\n```python\nx = 1\n```\n\n```text\n1\n```\n\n"
        "<!-- skip: needs CARL -->\n```python\nimport carl\n```\n\n"
        "```python\n# requires: numpy\nprint(x + 1)\n```\n"
    )
    blocks = parse_blocks(page, "p.md")
    assert [(b.line, b.output, b.skip, b.needs) for b in blocks] == [
        (3, "1\n", None, ()),
        (12, None, "needs CARL", ()),
        (16, None, None, ("numpy",)),
    ]
    script = page_script(blocks).splitlines()
    assert script[3] == "x = 1" and script[17] == "print(x + 1)"
    assert "import carl" not in script
    assert f"{MARKER!r} '3\\n'" in script[2] and f"{MARKER!r} '16\\n'" in script[15]
    assert outputs_by_block(f"{MARKER}3\n{MARKER}16\n2\n") == {3: "", 16: "2\n"}


def run_page(blocks: list[DocBlock], name: str, tmp_path: Path) -> subprocess.CompletedProcess:
    """Run the page script of ``blocks`` in the empty folder ``tmp_path/work``, headless.

    The script is ``tmp_path/script/<name>.py``, so a traceback names the page and its lines.
    Raises ``subprocess.TimeoutExpired`` after :data:`TIMEOUT_S` seconds.
    """
    script = tmp_path / "script" / f"{name}.py"
    script.parent.mkdir()
    script.write_text(page_script(blocks), encoding="utf-8")
    work = tmp_path / "work"
    work.mkdir()
    return subprocess.run(
        [sys.executable, str(script)],
        cwd=work,
        env={**os.environ, **HEADLESS_ENV},
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )


def test_a_failing_block_fails_its_page_at_its_page_line(tmp_path: Path) -> None:
    page = "# Page\n\n```python\nimport os\n```\n\nText.\n\n```python\nos.missing\n```\n"
    done = run_page(parse_blocks(page, "page.md"), "page.md", tmp_path)
    assert done.returncode == 1
    assert 'page.md.py", line 10' in done.stderr and "AttributeError" in done.stderr
    assert not list((tmp_path / "work").iterdir())


@pytest.mark.parametrize("path", CASES, ids=[str(p.relative_to(ROOT)) for p in CASES])
def test_the_page_runs_as_one_script(path: Path, tmp_path: Path) -> None:
    blocks = _page_blocks(path)
    needs = {m for b in blocks if b.skip is None for m in b.needs}
    missing = sorted(m for m in needs if importlib.util.find_spec(m) is None)
    if missing:
        pytest.skip(f"needs {', '.join(missing)}")
    if all(b.skip is not None for b in blocks):
        pytest.skip("; ".join(b.skip or "" for b in blocks))
    done = run_page(blocks, path.name, tmp_path)  # the script's name: the page's file name
    tail = f"{done.stdout[-3000:]}\n{done.stderr[-6000:]}"
    assert done.returncode == 0, f"{path.name} failed (its lines are the page's):\n{tail}"
    printed = outputs_by_block(done.stdout)
    for block in blocks:
        if block.skip is None and block.output is not None:
            assert printed[block.line] == block.output, f"{block.page}:{block.line} printed"
