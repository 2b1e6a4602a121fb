"""Optional progress bars (the ``progress`` extra): ``None`` when disabled or not installed.

On a terminal the bar is tqdm's. When the bar's stream is not a terminal (a log file, a pipe, a
batch job's output) tqdm's ``\\r`` redraws would pile up there, so :func:`progress_bar` returns a
:class:`LineProgress` instead: one log line (logger ``spalp._progress``, level INFO) each time
another tenth of the total is done, and one at the end.
"""

from __future__ import annotations

import logging
import sys
from typing import Any

__all__ = ["LineProgress", "progress_bar"]

log = logging.getLogger(__name__)

#: Lines a :class:`LineProgress` writes over its whole total (one per this fraction done).
LINES = 10


def progress_bar(total: int, enabled: bool = True, **kwargs: Any) -> Any:
    """A ``tqdm`` bar of ``total`` steps on a terminal, a :class:`LineProgress` elsewhere, or
    ``None`` (callers skip updates on ``None``) when disabled or tqdm is not installed."""
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    if not _is_terminal(kwargs.get("file") or sys.stderr):
        return LineProgress(
            total, desc=str(kwargs.get("desc") or ""), unit=str(kwargs.get("unit") or "it"),
            initial=int(kwargs.get("initial") or 0),
        )  # fmt: skip
    return tqdm(total=total, **kwargs)


def _is_terminal(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
        return False


class LineProgress:
    """The part of tqdm's interface the callers use (``n``, ``update``, ``set_postfix``,
    ``set_postfix_str``, ``close``), logging ``desc: n/total unit (p %) postfix`` lines."""

    def __init__(self, total: int, *, desc: str = "", unit: str = "it", initial: int = 0):
        self.total, self.desc, self.unit = int(total), desc, unit
        self.n = int(initial)
        self.postfix = ""
        self._logged = self._tenths()
        self.closed = False

    def _tenths(self) -> int:
        return LINES * self.n // self.total if self.total > 0 else 0

    def update(self, n: int = 1) -> None:
        self.n += int(n)
        tenths = self._tenths()
        if tenths > self._logged:
            self._logged = tenths
            self._line()

    def set_postfix(self, ordered_dict: dict[str, Any] | None = None, refresh: bool = True,
                    **kwargs: Any) -> None:  # fmt: skip
        items = {**(ordered_dict or {}), **kwargs}
        self.postfix = ", ".join(f"{k}={v}" for k, v in items.items())

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        self.postfix = str(s)

    def close(self) -> None:
        """Log the final count (unless the last line already said it)."""
        if self.closed:
            return
        self.closed = True
        if self._logged < LINES or self.n < self.total:
            self._line()

    def _line(self) -> None:
        share = f" ({100 * self.n / self.total:.0f} %)" if self.total > 0 else ""
        post = f" {self.postfix}" if self.postfix else ""
        label = f"{self.desc}: " if self.desc else ""
        log.info("%s%d/%d %s%s%s", label, self.n, self.total, self.unit, share, post)
