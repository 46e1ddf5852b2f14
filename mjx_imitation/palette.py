"""One colour per motion, shared by every view (the segmentation PNG, the rerun recording).

A colour is a function of the motion's name alone, not of its position in a repertoire, so a
motion has the same colour in every figure and recording whatever modules were loaded. The
stock motions have fixed colours; ``unknown`` (frames that fit no module) is grey; any other
motion (a user's via-point file) gets one of the remaining colours, picked by a stable hash of
its name (CRC-32, the same in every process).
"""

from __future__ import annotations

import zlib

from mjx_imitation.segmentation.config import UNKNOWN

__all__ = ["MOTION_RGB", "UNKNOWN_RGB", "motion_rgb", "motion_rgb_float", "motion_abbreviation"]

UNKNOWN_RGB = (150, 150, 150)

# tab10 colours (matplotlib's default cycle), bright enough for black text on top
MOTION_RGB: dict[str, tuple[int, int, int]] = {
    "stand": (44, 160, 44),  # green
    "walk": (31, 119, 180),  # blue
    "bow": (148, 103, 189),  # purple
    "wave_right": (214, 39, 40),  # red
    "wave_left": (255, 127, 14),  # orange
    UNKNOWN: UNKNOWN_RGB,
}

_OTHER_RGB = (
    (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207), (174, 199, 232),
    (255, 187, 120), (152, 223, 138), (255, 152, 150),
)  # fmt: skip


def motion_rgb(motion: str) -> tuple[int, int, int]:
    """The colour of a motion (label), 0-255 RGB."""
    if motion in MOTION_RGB:
        return MOTION_RGB[motion]
    return _OTHER_RGB[zlib.crc32(str(motion).encode()) % len(_OTHER_RGB)]


def motion_rgb_float(motion: str) -> tuple[float, float, float]:
    """The colour of a motion as matplotlib's 0-1 RGB."""
    return tuple(c / 255.0 for c in motion_rgb(motion))  # type: ignore[return-value]


def motion_abbreviation(motion: str) -> str:
    """A short form of a motion's name for labels that do not fit: the initials of its
    ``_``-separated parts ("wave_right" -> "WR", "stand" -> "S"); ``unknown`` -> "?"."""
    if motion == UNKNOWN:
        return "?"
    return "".join(p[0] for p in str(motion).split("_") if p).upper() or "?"
