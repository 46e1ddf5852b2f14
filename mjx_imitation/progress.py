"""Progress lines as people read them: durations, and the ETA of a batch of similar items.

Pure functions, no I/O: the command-line modules and ``train`` print what these return.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["format_duration", "remaining_s"]


def format_duration(seconds: float) -> str:
    """``4.2 s``, ``42 s``, ``3m 15s``, ``1h 05m``: a duration as a progress line shows it."""
    if seconds < 9.95:
        return f"{max(seconds, 0.0):.1f} s"
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60}m {s % 60:02d}s"
    return f"{s // 3600}h {s % 3600 // 60:02d}m"


def remaining_s(item_seconds: Sequence[float], left: int) -> float | None:
    """Seconds the ``left`` items still to do will take, from the seconds of those done.

    The first item pays the one-off compile, so once two are done it is left out of the mean
    (``[60, 2, 4]`` and 10 left: 30 s); with one done its time is all there is. None before any
    item is done; 0.0 when none is left.
    """
    if left <= 0:
        return 0.0
    if not item_seconds:
        return None
    later = item_seconds[1:] or item_seconds
    return left * sum(later) / len(later)
