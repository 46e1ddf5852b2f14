"""Typed errors for bad input, raised outside jit with exact messages.

Every error names the file and, where it applies, the line or entry, so the CLI can print one
line and exit non-zero without a traceback.
"""

from __future__ import annotations


class MjxImitationError(Exception):
    """Base class of every error the CLI reports to a user as one line (exit code 2)."""


class InputFileError(MjxImitationError, ValueError):
    """A file a user gave us is malformed.

    Attributes:
      path: the file.
      where: a line number (int, 1-based) or an entry name (str), or None for the whole file.
      reason: what was expected.
    """

    def __init__(self, path, reason: str, where: int | str | None = None):
        self.path = str(path)
        self.where = where
        self.reason = reason
        if where is None:
            loc = self.path
        elif isinstance(where, int):
            loc = f"{self.path}:{where}"
        else:
            loc = f"{self.path}: {where}"
        super().__init__(f"{loc}: {reason}")


class ConfigError(MjxImitationError, ValueError):
    """A configuration key or value is unknown, of the wrong type or out of range."""


class RecordingTooShortError(MjxImitationError, ValueError):
    """A recording is shorter than what an analysis needs (for example one motion cycle)."""


class RecordingLimitError(InputFileError):
    """A recording over one of its stated bounds (:class:`mjx_imitation.mocap.limits.RecordingLimits`):
    too many frames, too long a span, an NPZ declaring more than it may hold; refused before the
    memory is allocated, the message naming the file, what was found and the limit."""


class ClockGapError(RecordingLimitError):
    """A recording whose clock jumps by more than ``RecordingLimits.max_clock_gap_s``: refused,
    never interpolated across (``segment --gaps split`` segments the pieces separately)."""


class UsageError(MjxImitationError, ValueError):
    """Command-line arguments that do not parse (a bad choice, a value of the wrong type, a missing
    or unknown argument), do not go together, or are out of range."""


class RenderUnavailableError(MjxImitationError, RuntimeError):
    """Rendering cannot run here: no OpenGL backend or video encoder; the message says what to install."""


class OutputError(MjxImitationError):
    """An output file or directory cannot be written (a missing or unwritable parent, a directory
    where a file is expected, a full disk); the message names the path and the reason."""


class InputWarning(UserWarning):
    """Input that is used, but looks wrong (a clock that jumps back, an implausible skeleton, a
    corrupt checkpoint skipped for an older one); the command line prints it as one line."""
