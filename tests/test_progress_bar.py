"""The progress bar: its text (``progress.bar``, ``progress.status_text``, values by hand) and the
terminal writer (``cli._terminal.StatusBar``): drawn in place on an interactive terminal only,
never in a pipe, a file or CI; the progress lines printed above it either way."""

from __future__ import annotations

import io

import pytest

from mjx_imitation import progress
from mjx_imitation.cli._terminal import StatusBar, interactive


def test_bar_by_hand():
    assert progress.bar(8, 20) == "[########------------] 8/20"
    assert progress.bar(1, 3, width=6) == "[##----] 1/3"
    assert progress.bar(0, 5, width=4) == "[----] 0/5"
    assert progress.bar(7, 5, width=4) == "[####] 5/5"  # clipped
    assert progress.bar(0, 0, width=4) == "[----] 0/0"


def test_status_text():
    assert progress.status_text("learn", 12, 100, 190.0) == "learn [##------------------] 12/100  ETA 3m 10s"
    assert progress.status_text("learn", 12, 100, None) == "learn [##------------------] 12/100"
    assert progress.status_text("segment", 3, 3, 5.0) == "segment [####################] 3/3"


class _Tty(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.parametrize("stream, environ, want", [
    (_Tty(), {}, True),
    (_Tty(), {"CI": "true"}, False),  # CI services set CI
    (_Tty(), {"TERM": "dumb"}, False),
    (io.StringIO(), {}, False),  # a pipe or a file
])  # fmt: skip
def test_interactive(stream, environ, want):
    assert interactive(stream, environ) is want


def test_bar_on_a_terminal_is_redrawn_under_the_lines():
    tty = _Tty()
    with StatusBar(tty, environ={}) as bar:
        assert bar.enabled
        bar.show("learn [#---] 1/4")
        bar.line("[learn 2/4] 1.2 s")
        bar.show("learn [##--] 2/4")
    assert tty.getvalue() == ("\r\033[Klearn [#---] 1/4"
                              "\r\033[K[learn 2/4] 1.2 s\n\r\033[Klearn [#---] 1/4"
                              "\r\033[Klearn [##--] 2/4"
                              "\r\033[K")  # erased at the end


def test_no_bar_in_a_pipe_or_in_ci_only_the_lines():
    for stream, environ in ((io.StringIO(), {}), (_Tty(), {"CI": "1"})):
        with StatusBar(stream, environ=environ) as bar:
            bar.show("learn [#---] 1/4")
            bar.line("[learn 2/4] 1.2 s")
        assert stream.getvalue() == "[learn 2/4] 1.2 s\n"
    quiet = _Tty()
    with StatusBar(quiet, enabled=False) as bar:  # --quiet
        bar.show("x")
    assert quiet.getvalue() == ""


def test_lines_can_go_to_another_stream():
    tty, out = _Tty(), io.StringIO()
    bar = StatusBar(tty, environ={})
    bar.show("b")
    bar.line("to stdout", out)
    assert out.getvalue() == "to stdout\n"
    assert tty.getvalue() == "\r\033[Kb\r\033[K\r\033[Kb"
