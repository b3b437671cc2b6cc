"""The colours of a replay, and their two notations (three.js and CSS).

Each arm has its own colour, its reference ghost is a translucent green and
the tool's desired and actual paths are black and magenta: no arm shares a
colour with the ghost or a path, so the legend's swatches name each at a
glance.
"""

from __future__ import annotations

from collections.abc import Sequence

#: RGBA of each run's arm, in turn (matplotlib's C0, C1, C4, C5, C8: none
#: is the ghost's green or the actual trail's magenta).
RUN_COLORS = (
    (0.12, 0.47, 0.71, 1.0),
    (1.0, 0.5, 0.05, 1.0),
    (0.58, 0.4, 0.74, 1.0),
    (0.55, 0.34, 0.29, 1.0),
    (0.74, 0.74, 0.13, 1.0),
)
#: RGBA of a reference ghost.
GHOST_COLOR = (0.17, 0.63, 0.17, 0.35)
#: RGB of the desired tool path, and of the actual one.
DESIRED_TRAIL_COLOR = 0x000000
ACTUAL_TRAIL_COLOR = 0xFF00FF


def rgb_int(rgba: Sequence[float]) -> int:
    """0xRRGGBB of an RGB(A) in [0, 1]."""
    r, g, b = (round(255 * float(c)) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def css(color: Sequence[float] | int) -> str:
    """CSS ``#rrggbb`` of an RGB(A) in [0, 1] or of a 0xRRGGBB."""
    value = color if isinstance(color, int) else rgb_int(color)
    return f"#{value:06x}"
