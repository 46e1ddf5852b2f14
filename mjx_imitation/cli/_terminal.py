"""A progress bar on the last line of an interactive terminal (stderr), redrawn in place.

The command-line modules print their progress lines through :meth:`StatusBar.line` (the record:
one line per update or file, also in a log) and show where they are with :meth:`StatusBar.show`
(the bar: ``progress.status_text``). The bar is drawn only on an interactive terminal: not when
stderr is a pipe or a file, not in CI (the ``CI`` environment variable, set by CI services), not
with ``TERM=dumb``; there :meth:`show` does nothing and the lines alone are printed.
"""

from __future__ import annotations

import os
import shutil
import sys
from typing import TextIO

__all__ = ["StatusBar", "interactive"]

_CLEAR = "\r\033[K"  # back to the line's start, erase to its end


def interactive(stream: TextIO, environ=None) -> bool:
    """Whether a bar may be drawn on ``stream``: a terminal, outside CI, not a dumb terminal."""
    environ = os.environ if environ is None else environ
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty()) and not environ.get("CI") and environ.get("TERM") != "dumb"


class StatusBar:
    """The bar of one command (a context manager: the bar is erased when the block ends).

    Args:
      stream: where the bar goes (default: sys.stderr at construction).
      enabled: draw it (default: :func:`interactive` of ``stream``); False for ``--quiet``.
    """

    def __init__(self, stream: TextIO | None = None, enabled: bool | None = None, environ=None):
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = interactive(self.stream, environ) if enabled is None else bool(enabled)
        self._text = ""  # the bar on screen ("" none)

    def show(self, text: str) -> None:
        """Draw ``text`` as the bar (cut to the terminal's width), replacing the last one."""
        if not self.enabled:
            return
        width = max(shutil.get_terminal_size((80, 24)).columns - 1, 10)
        self._text = text[:width]
        self.stream.write(_CLEAR + self._text)
        self.stream.flush()

    def line(self, text: str, file: TextIO | None = None) -> None:
        """Print a progress line (to ``file``, default the bar's stream) above the bar."""
        file = file if file is not None else self.stream
        bar = self._text
        self.clear()
        print(text, file=file, flush=True)
        if bar:
            self.show(bar)

    def clear(self) -> None:
        """Erase the bar (the next :meth:`show` draws it again)."""
        if self.enabled and self._text:
            self.stream.write(_CLEAR)
            self.stream.flush()
        self._text = ""

    def __enter__(self) -> "StatusBar":
        return self

    def __exit__(self, *exc) -> None:
        self.clear()
