"""Progress lines as people read them: durations, and the ETA of a batch of similar items.

Pure functions, no I/O: the command-line modules and ``train`` print what these return.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["format_duration", "remaining_s", "bar", "status_text", "eta_text", "compiled_line", "update_line"]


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


def eta_text(info: dict) -> str:
    """``ETA 3m 15s`` (learning: the rest of the launch), ``ETA fit 12 s, launch ~3m 10s`` (the
    baseline's fit: the launch's rest is a guess), or "" (nothing measured yet, or nothing left)."""
    phase_s, launch_s = info.get("phase_eta_s"), info.get("launch_eta_s")
    if launch_s is None or launch_s <= 0:
        return ""
    if info["phase"] == "learn":
        return f"ETA {format_duration(launch_s)}"
    fit = f"fit {format_duration(phase_s)}, " if phase_s else ""
    return f"ETA {fit}launch ~{format_duration(launch_s)}"


def compiled_line(info: dict) -> str:
    """The line after a launch's first update of a phase, which compiled its program."""
    what = "the baseline's fit update" if info["phase"] == "fit" else "the learning update"
    return f"compiled {what}: compile + update {info['update']} took {info['seconds']:.2f} s"


def update_line(info: dict) -> str:
    """A training update's progress line, from train's ``progress_fn`` info: ``[learn  12/100]
    52.10 s  ETA 1h 05m  via-points of update 11:  w_S=0.0: D 0.301 S 0.154 falls 115 | ...``."""
    eta = eta_text(info)
    head = (f"[{info['phase']} {info['update']:>3}/{info['of']}] {info['seconds']:6.2f} s"
            + (f"  {eta}" if eta else "") + f"  via-points of update {info['evaluated_update']}:")
    parts = [f"{g}: D {v['distance_m']:.3f} S {v['similarity']:.3f} falls {v['cumulative_falls']:.0f}"
             for g, v in info["groups"].items()]
    if len(parts) > 4:
        parts = parts[:2] + ["..."] + parts[-2:]
    return head + "  " + " | ".join(parts)
