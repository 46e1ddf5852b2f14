"""Bounds on a recording, checked before the memory they would take is allocated.

Every bound is a named constant, the default of a :class:`RecordingLimits` field; ``mocap.read``
and :func:`mjx_imitation.segmentation.segment_recording` take a ``limits=`` argument, and
``mjx-imitation segment`` has an option for each of the first three.

- ``max_frames`` (:data:`MAX_FRAMES`, 2,000,000: 18.5 h at 30 Hz): frames read from one file. A
  native CSV is refused at the first row past it, a native NPZ from the shapes its ``.npy``
  headers declare (nothing is loaded), any other format once parsed (its file holds at most
  ``resources.RECORDING_FILE_MAX_BYTES``).
- ``max_span_s`` (:data:`MAX_SPAN_S`, 86,400 s = 24 h): from the first frame to the last, of the
  recording or of each piece between clock gaps. The segmentation's analysis grid holds
  span x ``rate_hz`` frames; it is refused before that grid is made.
- ``max_clock_gap_s`` (:data:`MAX_CLOCK_GAP_S`, 60 s): a step of the clock longer than this is a
  gap (the capture paused, its clock was reset). A gap is never interpolated across: the
  recording is refused, or with ``gaps="split"`` (``segment --gaps split``) the pieces between
  gaps are segmented separately. Shorter holes, where the tracker lost the person for a few
  seconds (up to 8 s in the shared UTKinect recordings), are masked frame by frame as before
  (``SegmentationConfig.max_gap_s``): their frames get no label.
- ``npz_max_bytes`` (:data:`NPZ_MAX_BYTES`, 2 GiB): the bytes the arrays read from an NPZ
  (``time``, ``joints``, ``confidence``, ``up``) declare, all together.
- ``npz_max_ratio`` (:data:`NPZ_MAX_RATIO`, 50): those declared bytes over the file's size. A
  recording's float64 arrays deflate to no less than about half their size (a constant
  confidence array further, but it is a fifth of the data), so 50 is a decompression bomb, not
  a recording. Declared sizes under ``npz_ratio_floor_bytes`` (:data:`NPZ_RATIO_FLOOR_BYTES`,
  16 MiB) are not held to it: a small file cannot take much memory whatever it holds.

Each violation raises a one-line :class:`~mjx_imitation.errors.RecordingLimitError` (a clock gap:
:class:`~mjx_imitation.errors.ClockGapError`) naming the file, what was found and the limit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjx_imitation.errors import ClockGapError, ConfigError, RecordingLimitError

__all__ = ["MAX_FRAMES", "MAX_SPAN_S", "MAX_CLOCK_GAP_S", "NPZ_MAX_BYTES", "NPZ_MAX_RATIO",
           "NPZ_RATIO_FLOOR_BYTES", "GAP_CHOICES", "RecordingLimits", "check_frames", "clock_gaps",
           "pieces"]

MAX_FRAMES = 2_000_000
MAX_SPAN_S = 86_400.0
MAX_CLOCK_GAP_S = 60.0
NPZ_MAX_BYTES = 2 << 30
NPZ_MAX_RATIO = 50.0
NPZ_RATIO_FLOOR_BYTES = 16 << 20
GAP_CHOICES = ("refuse", "split")
"""What a clock gap does to a recording: ``refuse`` it (the default), or ``split`` it there."""


def _seconds(seconds: float) -> str:
    """``12.5 s``, or ``90000 s (25.0 h)`` from an hour on."""
    return f"{seconds:.6g} s" + (f" ({seconds / 3600:.1f} h)" if seconds >= 3600 else "")


@dataclasses.dataclass(frozen=True)
class RecordingLimits:
    """The bounds of one recording (defaults: the module's constants; see the module docstring).

    max_frames: frames in the file; max_span_s: seconds from the first frame to the last (of each
    piece); max_clock_gap_s: the longest step of the clock that is not a gap (s);
    npz_max_bytes: bytes an NPZ's arrays may declare; npz_max_ratio: declared bytes per byte of
    the NPZ file, above npz_ratio_floor_bytes declared. Checked on construction (ConfigError
    naming the field).
    """

    max_frames: int = MAX_FRAMES
    max_span_s: float = MAX_SPAN_S
    max_clock_gap_s: float = MAX_CLOCK_GAP_S
    npz_max_bytes: int = NPZ_MAX_BYTES
    npz_max_ratio: float = NPZ_MAX_RATIO
    npz_ratio_floor_bytes: int = NPZ_RATIO_FLOOR_BYTES

    def __post_init__(self):
        for name in ("max_frames", "npz_max_bytes", "npz_ratio_floor_bytes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ConfigError(f"RecordingLimits.{name} must be a whole number >= 1, got {v!r}")
        for name in ("max_span_s", "max_clock_gap_s", "npz_max_ratio"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"RecordingLimits.{name} must be a finite number > 0, got {v!r}")

    def check_npz(self, path, frames: int, declared_bytes: int, file_bytes: int) -> None:
        """Refuse an NPZ from its headers: ``frames`` rows, ``declared_bytes`` in the arrays to
        read, a file of ``file_bytes``."""
        check_frames(path, frames, self)
        if declared_bytes > self.npz_max_bytes:
            raise RecordingLimitError(
                path, f"its arrays declare {declared_bytes} bytes, over the {self.npz_max_bytes} an "
                "NPZ may hold (npz_max_bytes); nothing was loaded")
        ratio = declared_bytes / max(file_bytes, 1)
        if declared_bytes > self.npz_ratio_floor_bytes and ratio > self.npz_max_ratio:
            raise RecordingLimitError(
                path, f"its arrays declare {declared_bytes} bytes, {ratio:.0f} times the file's "
                f"{file_bytes}, over the ratio of {self.npz_max_ratio:g} a recording decompresses "
                "to (npz_max_ratio); nothing was loaded")


def check_frames(path, frames: int, limits: RecordingLimits | None = None, *,
                 at_least: bool = False) -> None:
    """Refuse a recording of more than ``limits.max_frames`` frames (RecordingLimitError);
    ``at_least``: ``frames`` is a count stopped there, not the file's total."""
    limits = limits or RecordingLimits()
    if frames > limits.max_frames:
        found = f"more than {limits.max_frames} frames" if at_least else f"{frames} frames"
        raise RecordingLimitError(
            path, f"{found}, over the {limits.max_frames} a recording may have (max_frames, "
            "segment --max-frames)")


def clock_gaps(time, limits: RecordingLimits | None = None) -> np.ndarray:
    """Rows i of ``time`` [T] (s) after which the clock jumps by more than
    ``limits.max_clock_gap_s``: the gaps, as indices into ``np.diff(time)``."""
    limits = limits or RecordingLimits()
    time = np.asarray(time, np.float64)
    return np.flatnonzero(np.diff(time) > limits.max_clock_gap_s)


def pieces(recording, limits: RecordingLimits | None = None, gaps: str = "refuse") -> list[slice]:
    """The stretches of ``recording`` (row slices) to segment: the whole recording, or with
    ``gaps="split"`` the pieces between its clock gaps (:func:`clock_gaps`).

    Raises ClockGapError for a gap when ``gaps="refuse"`` (naming the first gap's time and length
    and how many there are), RecordingLimitError for a piece spanning more than
    ``limits.max_span_s``, ConfigError for another ``gaps``.
    """
    limits = limits or RecordingLimits()
    if gaps not in GAP_CHOICES:
        raise ConfigError(f"gaps must be one of {', '.join(GAP_CHOICES)}, got {gaps!r}")
    time = np.asarray(recording.time, np.float64)
    cut = clock_gaps(time, limits)
    if len(cut) and gaps == "refuse":
        i = int(cut[0])
        more = f" (and {len(cut) - 1} more)" if len(cut) > 1 else ""
        raise ClockGapError(
            recording.path, f"the clock jumps by {time[i + 1] - time[i]:.6g} s after {time[i]:.6g} s "
            f"(to {time[i + 1]:.6g} s){more}, a gap over the {limits.max_clock_gap_s:g} s "
            "allowed (max_clock_gap_s, segment --max-gap); not interpolated across: "
            "segment --gaps split segments the pieces separately")
    edges = [0, *(int(i) + 1 for i in cut), len(time)]
    out = [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]
    for s in out:
        span = float(time[s.stop - 1] - time[s.start])
        if span > limits.max_span_s:
            where = "" if len(out) == 1 else f" from {time[s.start]:.6g} s"
            raise RecordingLimitError(
                recording.path, f"spans {_seconds(span)}{where}, over the "
                f"{_seconds(limits.max_span_s)} a recording may span (max_span_s, segment "
                "--max-span)")
    return out
