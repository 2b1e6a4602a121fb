"""A griffe extension of the docs site (``mkdocs.yml``): spalp's docstrings as Markdown.

spalp's docstrings are NumPy style with reStructuredText inside, read in a terminal or an editor
as often as on the site. Before mkdocstrings parses one, this extension rewrites what Markdown
would show as noise, and nothing else:

- Sphinx roles, ``:class:`~spalp.rl.vec.CurriculumVecEnv``` or ``:func:`make```, become code
  (``CurriculumVecEnv``, ``make``: the last part with ``~``, the whole target without);
- ``Name <https://...>`_`` links become Markdown links;
- a run of doctest lines (``>>>`` and their ``...`` continuations) becomes a fenced code block
  (Markdown would read ``>>>`` as three nested quotes);
- a paragraph ending in ``::`` before an indented block ends in ``:`` (the block stays code);
- in a ``Parameters`` / ``Attributes`` / ``Other Parameters`` section, the short form
  ``name: description`` becomes ``name`` and the description on the next line, indented, which
  is the form the NumPy parser reads (it would drop the text after the colon otherwise), and an
  item of several names (``low, high:``) one item per name (else all would show the first
  name's type and default).

The docstrings in the sources are not changed.
"""

from __future__ import annotations

import re
from typing import Any

from griffe import Extension, Object

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|attr|data|exc|obj|const):`(~?)([^`]+)`")
_RST_LINK = re.compile(r"`([^`<]+?)\s*<(https?://[^>]+)>`__?")
_SECTION = {"parameters", "attributes", "other parameters"}
#: An item's first line: its name(s), then ``: text``, or nothing (not ``name : type``).
_ITEM = re.compile(r"^(\*{0,2}[A-Za-z_]\w*(?:,\s*\*{0,2}[A-Za-z_]\w*)*)(?::\s*(\S.*)?|\s*)$")
_DASHES = re.compile(r"^-{3,}\s*$")


def _role(match: re.Match[str]) -> str:
    target = match[2].strip()
    if match[1]:
        target = target.rsplit(".", 1)[-1]
    return f"`{target}`"


def _doctests(lines: list[str]) -> list[str]:
    """Runs of ``>>>`` lines (with their ``...`` lines) fenced as Python console blocks."""
    out: list[str] = []
    inside = False
    for line in lines:
        is_test = line.startswith(">>>") or (inside and line.startswith("..."))
        if is_test and not inside:
            out.append("```pycon")
            inside = True
        elif inside and not is_test:
            if line.strip():  # the expected output of the last statement
                out.append(line)
                continue
            out.append("```")
            inside = False
        out.append(line)
    if inside:
        out.append("```")
    return out


def _items(lines: list[str]) -> list[str]:
    """The items of the parameter-like sections in the form the NumPy parser reads.

    ``name: text`` becomes ``name`` and ``text`` on the next line, indented; an item of several
    names (``low, high: text`` or ``low, high``) becomes one item per name with the same text, so
    that each name gets its own type and default from the signature.
    """
    out: list[str] = []
    section, i = None, 0
    while i < len(lines):
        line = lines[i]
        following = lines[i + 1] if i + 1 < len(lines) else ""
        item = _ITEM.match(line) if section in _SECTION else None
        if _DASHES.match(following) and line.strip():
            section = line.strip().lower()
        elif item and (item[2] or "," in item[1]):
            body = [f"    {item[2]}"] if item[2] else []
            i += 1
            while i < len(lines) and (lines[i].startswith(" ") or not lines[i].strip()):
                body.append(lines[i])
                i += 1
            for name in re.split(r",\s*", item[1]):
                out += [name, *body]
            continue
        out.append(line)
        i += 1
    return out


def markdown_docstring(text: str) -> str:
    """A docstring's text (dedented, as griffe holds it) rewritten for Markdown."""
    text = _RST_LINK.sub(r"[\1](\2)", _ROLE.sub(_role, text))
    lines = text.split("\n")
    for i, line in enumerate(lines):
        nxt = next((n for n in lines[i + 1 :] if n.strip()), "")
        if line.rstrip().endswith("::") and nxt.startswith(" "):
            lines[i] = line.rstrip()[:-2].rstrip() + ":" if line.strip() != "::" else ""
    return "\n".join(_items(_doctests(lines)))


class SpalpDocstrings(Extension):
    """Rewrites every docstring of the loaded objects with :func:`markdown_docstring`."""

    def on_object(self, *, obj: Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown_docstring(obj.docstring.value)
