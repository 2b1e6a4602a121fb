"""Directory locks: one process at a time may work in a sweep or run directory.

The lock is an exclusive, non-blocking ``flock`` on ``<dir>/.lock``. The kernel releases it when
its last holder dies (SIGKILL included), so a killed process leaves no stale lock; the file itself
stays and only tells who held it last.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["LOCK", "DirectoryLockedError", "directory_lock"]

#: The lock file inside a locked directory.
LOCK = ".lock"


class DirectoryLockedError(ValueError):
    """Another process holds the directory's lock (``<dir>/.lock``)."""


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
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)  # the umask decides the mode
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
