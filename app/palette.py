"""The colour of each dancer, the same in every view, table and list.

Okabe and Ito's colour-blind-safe palette ("Color Universal Design"), in an
order whose neighbours differ for every common colour-vision deficiency and
stand out on the views' dark background.  Green is left out: the views use
it for tracked joints.  Body slot k (0-based, as in the motion arrays)
takes colour k, wrapping after six; a slot keeps its colour in every view.
"""

from __future__ import annotations

DANCER_COLORS_RGB: tuple[tuple[int, int, int], ...] = (
    (230, 159, 0),    # orange
    (86, 180, 233),   # sky blue
    (204, 121, 167),  # reddish purple
    (240, 228, 66),   # yellow
    (213, 94, 0),     # vermillion
    (100, 150, 230),  # blue (Okabe-Ito's 0, 114, 178, lightened for a dark background)
)


def body_rgb(slot: int) -> tuple[int, int, int]:
    """0-255 RGB of body slot ``slot`` (0-based)."""
    return DANCER_COLORS_RGB[slot % len(DANCER_COLORS_RGB)]


def body_rgba_f(slot: int, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """0-1 RGBA of body slot ``slot``, as the GL items take it."""
    r, g, b = body_rgb(slot)
    return (r / 255.0, g / 255.0, b / 255.0, alpha)


def body_hex(slot: int) -> str:
    """``#rrggbb`` of body slot ``slot``, for style sheets and rich text."""
    return "#{:02x}{:02x}{:02x}".format(*body_rgb(slot))
