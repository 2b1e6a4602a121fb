"""Directory locks: one process at a time may work in a sweep or run directory.

The lock is an exclusive, non-blocking ``flock`` on ``<dir>/.lock``. The kernel releases it when
its last holder dies (SIGKILL included), so a killed process leaves no stale lock; the file itself
stays and only tells who held it last.
"""

from __future__ import annotations

import os
import socket
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from spalp._paths import UnsafePathError

__all__ = ["LOCK", "DirectoryLockedError", "directory_lock"]

#: The lock file inside a locked directory.
LOCK = ".lock"


class DirectoryLockedError(ValueError):
    """Another process holds the directory's lock (``<dir>/.lock``)."""


def _open_lock_file(path: Path) -> int:
    """A descriptor of the lock file, created if missing; never through a symbolic link.

    ``O_NOFOLLOW`` refuses a link in the last component (``ELOOP``), so a link left at
    ``<dir>/.lock`` can never make spalp truncate or write the file it points to.
    """
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags, 0o666)  # the umask decides the mode
    except OSError as exc:
        if not path.is_symlink():
            raise
        raise UnsafePathError(
            f"the lock file {path} is a symbolic link (to {os.readlink(path)}); spalp never "
            "writes through a link: remove it"
        ) from exc
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise UnsafePathError(f"the lock file {path} is not a regular file: remove it")
    return fd


@contextmanager
def directory_lock(
    directory: str | os.PathLike[str],
    what: str,
    hint: str,
    error: type[DirectoryLockedError] = DirectoryLockedError,
    by: str = "process",
) -> Iterator[Path]:
    """Hold an exclusive lock on ``directory`` (created if missing) for the block.

    Raises ``error`` (a :class:`DirectoryLockedError`) at once when another process holds it; the
    message names ``what`` the directory is, who holds it (``by``: "sweep", "training"), the
    holder's pid and host, and ``hint`` (what to do instead).
    """
    import fcntl

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / LOCK
    fd = _open_lock_file(path)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "unknown"
            raise error(
                f"{what} {directory} is in use by another {by} ({holder}); {hint} (the lock "
                "goes away when that process exits, even when it is killed)"
            ) from None
        # Who holds it, for the message above (informative only: the flock is the lock).
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # closing the last descriptor releases the flock
