"""The ``mjx-imitation`` command (also ``python -m mjx_imitation``): subcommands, each with --help.

One module per subcommand, each with ``NAME``, ``add_parser(subparsers)`` (which sets
``func=run``) and ``run(args) -> int``; :data:`COMMANDS` lists them in --help order. Heavy imports
(JAX, MuJoCo, rerun) stay inside ``run``. Errors a user can cause (bad files, bad values) are
:class:`~mjx_imitation.errors.MjxImitationError` and are printed as one line, ``error: ...``, with
exit code 2 and no traceback; JSON outputs follow the interfaces in the README. Ctrl-C ends a
command with the one line ``interrupted`` and exit code 130, at any moment from the start of
:func:`main` on (``train`` saves the run first; SIGTERM ends it with ``terminated (SIGTERM)`` and
exit code 143): :mod:`mjx_imitation.cli._signals`.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from mjx_imitation import __version__
from mjx_imitation.cli import _signals
from mjx_imitation.errors import MjxImitationError, UsageError

__all__ = ["COMMANDS", "build_parser", "main"]

# The subcommand modules, in --help order; imported when first needed (``COMMANDS``), so that
# main() takes Ctrl-C before any import but the standard library's.
_COMMAND_MODULES = ("play", "bench", "segment", "train", "evaluate", "report", "export", "view", "render")


def __getattr__(name):
    if name == "COMMANDS":  # the subcommand modules, in --help order
        return tuple(importlib.import_module(f"{__name__}.{m}") for m in _COMMAND_MODULES)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
    for command in __getattr__("COMMANDS"):
        command.add_parser(sub)
    return parser


def main(argv=None) -> int:
    """Run one command line (``argv``: the arguments, default sys.argv[1:]); returns the exit code."""
    try:
        with _signals.interrupts():  # first: a Ctrl-C from here on ends in the one line below
            return _main(argv)
    except KeyboardInterrupt:
        _signals.after_interrupt(own_process=argv is None)
        print("interrupted", file=sys.stderr)
        return 130


def _main(argv) -> int:
    from mjx_imitation.cli._common import one_line_warnings, quiet_imports

    try:
        quiet_imports()
        one_line_warnings()
        os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
        args = build_parser().parse_args(argv)
        from mjx_imitation import xla_cpu

        xla_cpu.configure()  # before any JAX computation: the XLA:CPU LAPACK deadlock fix
        from mjx_imitation import compile_cache

        compile_cache.configure()  # a later command loads what an earlier one compiled
        return args.func(args)
    except MjxImitationError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
