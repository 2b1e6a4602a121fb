"""Progress of one test-set evaluation: ``evaluating target: 12/200 tasks``.

A tqdm bar on a terminal when tqdm (the ``progress`` extra) is installed; without it, or when
stderr is not a terminal (a log file), one log line (logger ``spalp.rl.eval_progress``, INFO)
when the evaluation starts and one when it ends. The bar is left on screen only when it is the only
one (``spalp evaluate``); below ``spalp train``'s progress bar it disappears when done.
"""

from __future__ import annotations

import logging
from typing import Any

from spalp._progress import LineProgress, progress_bar

__all__ = ["TaskProgress"]

log = logging.getLogger(__name__)


class TaskProgress:
    """Counts finished test episodes out of ``total``; silent when ``enabled`` is False.

    Parameters
    ----------
    total:
        Number of test tasks (one episode each).
    desc:
        What is evaluated (``"evaluating target"``).
    enabled:
        Show anything at all.
    """

    def __init__(self, total: int, desc: str = "evaluating", *, enabled: bool = True):
        self.total, self.desc, self.enabled, self.done = int(total), desc, enabled, 0
        self.bar: Any = None
        if enabled:
            self.bar = progress_bar(total, desc=desc, unit="task", leave=None, dynamic_ncols=True)
            if isinstance(self.bar, LineProgress):  # not a terminal: the two lines suffice
                self.bar = None
            if self.bar is None:
                log.info("%s: %d tasks ...", desc, total)

    def update(self, n: int = 1) -> None:
        """``n`` more episodes finished."""
        self.done += n
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        """The evaluation is over (or failed): close the bar or log the final count."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        elif self.enabled:
            log.info("%s: %d/%d tasks done", self.desc, self.done, self.total)
            self.enabled = False
