"""The ``mjx-imitation`` command (also ``python -m mjx_imitation``): subcommands, each with --help.

One module per subcommand, each with ``NAME``, ``add_parser(subparsers)`` (which sets
``func=run``) and ``run(args) -> int``; :data:`COMMANDS` lists them in --help order. Heavy imports
(JAX, MuJoCo, rerun) stay inside ``run``. Errors a user can cause (bad files, bad values) are
:class:`~mjx_imitation.errors.MjxImitationError` and are printed as one line, ``error: ...``, with
exit code 2 and no traceback; JSON outputs follow the interfaces in the README.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import os
import signal
import sys
import threading

from mjx_imitation import __version__
from mjx_imitation.cli import bench, evaluate, export, play, render, report, segment, train, view
from mjx_imitation.cli._common import one_line_warnings as _one_line_warnings
from mjx_imitation.cli._common import quiet_imports as _quiet_imports
from mjx_imitation.errors import MjxImitationError, UsageError

__all__ = ["COMMANDS", "build_parser", "main"]

COMMANDS = (play, bench, segment, train, evaluate, report, export, view, render)


class _OneLineParser(argparse.ArgumentParser):
    """argparse's parser, except that a refused command line (a bad choice, a value of the wrong
    type, a missing or unknown argument) is a UsageError, printed by :func:`main` in the one-line
    form of every other error, ``error: ...`` (exit code 2), instead of the usage text. The
    subparsers are of this class too (argparse makes them of the parent's class)."""

    def error(self, message):
        raise UsageError(f"{' '.join(str(message).split())} (see {self.prog} --help)")


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="mjx-imitation",
        description="Imitation learning of humanoid walking from KINECT-style demonstrations, in MJX.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv=None) -> int:
    with _ctrl_c_not_lost():
        try:
            _quiet_imports()
            _one_line_warnings()
            os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
            parser = build_parser()
            args = parser.parse_args(argv)
            from mjx_imitation import xla_cpu

            xla_cpu.configure()  # before any JAX computation: the XLA:CPU LAPACK deadlock fix
            return args.func(args)
        except MjxImitationError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130


def _in_gc_callback(frame) -> bool:
    """Whether ``frame`` (or a frame it was called from) runs one of ``gc.callbacks``."""
    codes = {getattr(cb, "__code__", None) for cb in gc.callbacks} - {None}
    while frame is not None and codes:
        if frame.f_code in codes:
            return True
        frame = frame.f_back
    return False


@contextlib.contextmanager
def _ctrl_c_not_lost():
    """Ctrl-C raises KeyboardInterrupt as Python's own handler does, except inside a garbage
    collector callback: there Python prints the exception as "ignored" and the command would run
    on as if no key had been pressed (JAX registers such a callback, and importing JAX collects
    often, so a Ctrl-C in a command's first second was lost). There the signal is delivered again
    20 ms later, outside the callback. Installed only over Python's default handler (in the main
    thread), and put back when the command returns."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return

    def handler(signum, frame):
        if _in_gc_callback(frame):
            threading.Timer(0.02, os.kill, (os.getpid(), signum)).start()
            return
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
