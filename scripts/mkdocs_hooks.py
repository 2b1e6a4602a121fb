"""mkdocs hooks of the docs site (``mkdocs.yml``): the README as home page, links fixed for it.

The pages are written to be read on a repository browser: the README links ``docs/teachers.md``,
a guide page may link ``../requirements/test.txt`` or a folder (``data/``). On the site:

- ``docs/index.md`` is replaced by README.md and ``docs/changelog.md`` by CHANGELOG.md
  (:data:`INCLUDED`), whose ``docs/...`` links (and links to each other) become site links;
- a link to a folder of docs/ becomes a link to its ``README.md`` or ``index.md`` page, when it
  has one;
- a link to a repository file outside docs/, or to a folder without such a page (the site has
  neither), becomes its path as code, ``requirements/test.txt``, after the link text when that
  text is not the path or its last part.

Fenced code blocks are left as they are. Links the hook does not rewrite are checked by mkdocs.
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path

#: A Markdown inline link that is not an image: ``[text](target)``, the target without spaces.
_LINK = re.compile(r"(?<!!)\[([^\]\n]+)\]\(([^)\s]+)\)")
_FENCE = re.compile(r"^\s*(```|~~~)")
#: Repository files outside docs/ that are pages of the site: {file: its page in docs/}.
INCLUDED = {"README.md": "index.md", "CHANGELOG.md": "changelog.md"}
_EXTERNAL = re.compile(r"^([a-z][a-z0-9+.-]*:|#|/)", re.IGNORECASE)


def _root(config) -> Path:
    return Path(config.config_file_path).resolve().parent


def _rewrite(target: str, page_in_repo: str, docs: str, root: Path, text: str) -> str | None:
    """The replacement of one link, or ``None`` to keep it."""
    if _EXTERNAL.match(target):
        return None
    path, hash_, anchor = target.partition("#")
    resolved = posixpath.normpath(posixpath.join(posixpath.dirname(page_in_repo), path))
    if resolved == ".." or resolved.startswith("../"):
        return None
    on_site = page_in_repo.startswith(f"{docs}/")
    site_dir = posixpath.dirname(page_in_repo) if on_site else docs  # the README is docs/index.md
    if resolved == docs or resolved.startswith(f"{docs}/"):
        if (root / resolved).is_dir():
            for index in ("README.md", "index.md"):
                if (root / resolved / index).is_file():
                    new = posixpath.relpath(posixpath.join(resolved, index), site_dir)
                    return f"[{text}]({new}{hash_}{anchor})"
            return _as_code(resolved + "/", text)
        if on_site:
            return None  # a page of the site linking a page of the site: mkdocs checks it
        return f"[{text}]({posixpath.relpath(resolved, site_dir)}{hash_}{anchor})"
    if resolved in INCLUDED:
        new = posixpath.relpath(posixpath.join(docs, INCLUDED[resolved]), site_dir)
        return f"[{text}]({new}{hash_}{anchor})"
    if not (root / resolved).exists():
        return None
    return _as_code(resolved + "/" if (root / resolved).is_dir() else resolved, text)


def _as_code(path: str, text: str) -> str:
    """A repository path the site does not hold, as code after the link text (unless the same)."""
    name = text.strip("`").rstrip("/")
    same = name in (path.rstrip("/"), posixpath.basename(path.rstrip("/")))
    return f"`{path}`" if same else f"{text} (`{path}`)"


def rewrite_links(markdown: str, page_in_repo: str, root: Path, docs: str = "docs") -> str:
    """``markdown`` of the repository file ``page_in_repo`` with its links fixed for the site."""
    out, fenced = [], False
    for line in markdown.splitlines(keepends=True):
        if _FENCE.match(line):
            fenced = not fenced
        if not fenced:

            def fix(match: re.Match[str]) -> str:
                new = _rewrite(match[2], page_in_repo, docs, root, match[1])
                return match[0] if new is None else new

            line = _LINK.sub(fix, line)
        out.append(line)
    return "".join(out)


def on_page_markdown(markdown: str, page, config, files) -> str:
    """mkdocs hook: the pages of :data:`INCLUDED` from their files; every page's links fixed."""
    root = _root(config)
    docs = Path(config.docs_dir).resolve().relative_to(root).as_posix()
    for name, site_page in INCLUDED.items():
        if page.file.src_uri == site_page:
            text = (root / name).read_text(encoding="utf-8")
            return rewrite_links(text, name, root, docs)
    return rewrite_links(markdown, f"{docs}/{page.file.src_uri}", root, docs)
