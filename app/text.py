"""How the app writes times and names dancers: one formatter each, used by every view."""

from __future__ import annotations

import math


def format_clock(seconds: float) -> str:
    """``mm:ss.s`` rounded to the tenth (59.96 -> ``01:00.0``, 83.25 -> ``01:23.2``);
    hours run on as minutes (``75:00.0``); negative or NaN reads as 0."""
    if not math.isfinite(seconds) or seconds < 0:
        seconds = 0.0
    tenths = int(round(seconds * 10))
    minutes, tenths = divmod(tenths, 600)
    return f"{minutes:02d}:{tenths // 10:02d}.{tenths % 10}"


def body_label(slot: int, names=None, *, short: bool = False) -> str:
    """What body slot ``slot`` (0-based) is called: the name given to it in
    ``names`` (a sequence indexed by slot, as a take's ``body_names``), else
    ``Dancer N`` (``N`` alone when ``short``, for the label at a dancer's head)."""
    if names and 0 <= slot < len(names) and isinstance(names[slot], str) and names[slot].strip():
        return names[slot].strip()
    return str(slot + 1) if short else f"Dancer {slot + 1}"
