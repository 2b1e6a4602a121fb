"""Teacher labels, built and parsed in one place: ``spalp(rb=-0.4)``, ``alp-gmm``, ...

A label names a teacher configuration in tables, plots and run-directory names. Only the
reward bound of SPALP goes into it (every other option is the same across a sweep's rows or is
given its own label by the user).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

__all__ = ["parse_teacher_label", "teacher_label"]

_SPALP = re.compile(r"spalp\(rb=(?P<rb>[^()]+)\)")


def teacher_label(name: str, options: Mapping[str, Any]) -> str:
    """The label of teacher ``name`` with ``options``: ``spalp(rb=-0.4)`` or just ``name``."""
    if name == "spalp" and options.get("reward_bound") is not None:
        return f"spalp(rb={float(options['reward_bound']):g})"
    return name


def parse_teacher_label(label: str) -> tuple[str, float | None]:
    """``(name, reward_bound)`` of a label made by :func:`teacher_label`.

    ``parse_teacher_label("spalp(rb=-0.4)") == ("spalp", -0.4)``; any other label is a name with
    no bound: ``("alp-gmm", None)``.
    """
    match = _SPALP.fullmatch(label)
    if match is None:
        return label, None
    return "spalp", float(match["rb"])
