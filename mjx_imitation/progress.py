"""Progress lines as people read them: durations, and the ETA of a batch of similar items.

Pure functions, no I/O: the command-line modules and ``train`` print what these return.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["format_duration", "remaining_s", "bar", "status_text"]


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


def bar(done: int, total: int, width: int = 20) -> str:
    """``[########------------] 8/20``: ``done`` of ``total`` as ``width`` cells (clipped to
    0..total; a total of 0 shows an empty bar)."""
    total = max(int(total), 0)
    done = min(max(int(done), 0), total)
    full = int(width * done / total) if total else 0
    return f"[{'#' * full}{'-' * (width - full)}] {done}/{total}"


def status_text(what: str, done: int, total: int, eta_s: float | None = None) -> str:
    """The progress bar's line: ``learn [####----------------] 12/100  ETA 3m 10s`` (no ETA while
    none is known, or when nothing is left)."""
    eta = f"  ETA {format_duration(eta_s)}" if eta_s is not None and eta_s > 0 and done < total else ""
    return f"{what} {bar(done, total)}{eta}"
