"""The one rule of the package's reprs: a line a notebook can show, at most :data:`REPR_CHARS` characters."""
from __future__ import annotations

from typing import Iterable

REPR_CHARS = 1000
"""Upper bound of the length of the repr of every public object [characters]."""
CLIPPED = " ...>"


def clip(text: str, limit: int = REPR_CHARS) -> str:
    """``text`` cut to at most ``limit`` characters (ending with ``...>`` when cut)."""
    text = str(text)
    return text if len(text) <= limit else text[:limit - len(CLIPPED)] + CLIPPED


def listing(items: Iterable[str], *, budget: int = 400) -> str:
    """Comma-separated ``items`` within about ``budget`` characters; then ``... (N more)``."""
    items = list(items)
    shown, used = [], 0
    for k, item in enumerate(items):
        if shown and used + len(item) > budget:
            shown.append(f"... ({len(items) - k} more)")
            break
        shown.append(item)
        used += len(item) + 2
    return ", ".join(shown)
