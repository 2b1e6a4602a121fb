"""Optional tqdm progress bars (the ``progress`` extra): ``None`` when disabled or not installed."""

from __future__ import annotations

from typing import Any

__all__ = ["progress_bar"]


def progress_bar(total: int, enabled: bool = True, **kwargs: Any) -> Any:
    """A ``tqdm`` bar of ``total`` steps, or ``None`` (callers skip updates on ``None``)."""
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, **kwargs)
