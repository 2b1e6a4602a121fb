"""Directories under an output folder, never through a symbolic link.

A command writes only inside the folder it was given (``--out``). The folder itself may be a link
(the user named it), but nothing a command creates or enters below it may be: a link left in the
folder (``<out>/runs -> /elsewhere``) would otherwise carry every write outside. Each directory
below the root is checked component by component with ``lstat`` (links are not followed), created
where missing, and checked again after creation (a link put there meanwhile is refused too).
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

__all__ = ["UnsafePathError", "check_not_link", "os_error_line", "safe_dir", "safe_file"]


class UnsafePathError(ValueError):
    """A path below an output folder is a symbolic link, or not a directory, or leaves it."""


def _refuse_link(path: Path, root: Path) -> None:
    target = os.readlink(path)
    raise UnsafePathError(
        f"{path} is a symbolic link (to {target}); spalp writes only inside {root} and never "
        "through a link: remove the link, or give another output folder"
    )


def check_not_link(path: str | os.PathLike[str], root: str | os.PathLike[str]) -> Path:
    """``path`` unless it is a symbolic link (:class:`UnsafePathError` naming it and ``root``)."""
    path = Path(path)
    if path.is_symlink():
        _refuse_link(path, Path(root))
    return path


def _relative_parts(root: Path, path: Path) -> tuple[str, ...]:
    try:
        rel = path.relative_to(root)
    except ValueError:
        raise UnsafePathError(f"{path} is not inside the output folder {root}") from None
    if any(part in ("..", "") for part in rel.parts):
        raise UnsafePathError(f"{path} leaves the output folder {root} ('..' in the path)")
    return rel.parts


def safe_dir(
    root: str | os.PathLike[str], path: str | os.PathLike[str], *, create: bool = True
) -> Path:
    """``path`` (a directory at or below ``root``), made where missing, with no link below ``root``.

    ``root`` itself is created when missing and may be a link. Every component of ``path`` below
    ``root`` must be a real directory (not a symbolic link, not a file): otherwise
    :class:`UnsafePathError` names the component. With ``create=False`` missing components are
    left missing (and checked only as far as they exist).
    """
    root, path = Path(root), Path(path)
    if create:
        root.mkdir(parents=True, exist_ok=True)
    current = root
    for part in _relative_parts(root, path):
        current = current / part
        if create:
            try:
                current.mkdir()
            except FileExistsError:
                pass
        try:
            mode = current.lstat().st_mode
        except FileNotFoundError:
            if create:
                raise
            return path
        if stat.S_ISLNK(mode):
            _refuse_link(current, root)
        if not stat.S_ISDIR(mode):
            raise UnsafePathError(f"{current} is in the way: spalp needs a directory there")
    return path


def safe_file(root: str | os.PathLike[str], path: str | os.PathLike[str]) -> Path:
    """``path`` (a file below ``root``) with its directory made by :func:`safe_dir`; not a link."""
    path = Path(path)
    safe_dir(root, path.parent)
    return check_not_link(path, root)


#: What went wrong, by errno, for :func:`os_error_line` (the OS's own text gives the reason).
_OS_WHAT = {
    errno.EEXIST: "a file is in the way",
    errno.ENOTDIR: "not a directory",
    errno.EISDIR: "a directory where a file was expected",
    errno.EACCES: "no permission",
    errno.EPERM: "operation not permitted",
    errno.ENOENT: "cannot find or create it",
    errno.ENAMETOOLONG: "path or file name too long",
    errno.ELOOP: "symbolic link refused",
    errno.ENOSPC: "no space left",
    errno.EROFS: "read-only file system",
    errno.ENOTEMPTY: "directory not empty",
}


def os_error_line(exc: OSError) -> str:
    """``<what> (<path>): <reason>`` for an OS error; its own message when it names no errno."""
    if exc.errno is None or exc.strerror is None:
        return str(exc)
    what = _OS_WHAT.get(exc.errno, "cannot read or write a file")
    paths = [str(p) for p in (exc.filename, exc.filename2) if p is not None]
    where = f" ({' -> '.join(paths)})" if paths else ""
    return f"{what}{where}: {exc.strerror}"
