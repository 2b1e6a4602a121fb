"""Teacher labels, built and parsed in one place: ``spalp(rb=-0.4)``, ``alp-gmm``, ...

A label names a teacher configuration in tables, plots and run-directory names. Only the
reward bound of SPALP goes into it (every other option is the same across a sweep's rows or is
given its own label by the user).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

__all__ = ["label_variant", "parse_teacher_label", "teacher_label"]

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


def label_variant(label: str) -> str:
    """The variant a label names, without the options a sweep or a protocol appended to it:
    ``"alp-gmm-alp_scalenone-max_historyNone"`` -> ``"alp-gmm"``,
    ``"spalp-scaled-max_history2000-reward_bound-0.2"`` -> ``"spalp-scaled"``; a label
    with no ``-<option><value>`` suffix (``"spalp(rb=-0.4)"``, ``"random"``) is its own variant.

    The options are the constructor parameters of the registered teachers.
    """
    from spalp.teachers import available, get_class

    names = {p for t in available() for p in get_class(t)._param_names}
    cut = [i for i in range(1, len(label)) if label[i - 1] == "-" and label.startswith(
        tuple(names), i)]  # fmt: skip
    return label[: cut[0] - 1] if cut else label
