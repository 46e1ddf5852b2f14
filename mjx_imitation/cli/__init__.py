"""The ``mjx-imitation`` command (also ``python -m mjx_imitation``): subcommands, each with --help.

One module per subcommand, each with ``NAME``, ``add_parser(subparsers)`` (which sets
``func=run``) and ``run(args) -> int``; :data:`COMMANDS` lists them in --help order. Heavy imports
(JAX, MuJoCo, rerun) stay inside ``run``. Errors a user can cause (bad files, bad values) are
:class:`~mjx_imitation.errors.MjxImitationError` and are printed as one line, ``error: ...``, with
exit code 2 and no traceback; JSON outputs follow the interfaces in the README.
"""

from __future__ import annotations

import argparse
import os
import sys

from mjx_imitation import __version__
from mjx_imitation.cli import bench, export, play, render, report, segment, train, view
from mjx_imitation.cli._common import one_line_warnings as _one_line_warnings
from mjx_imitation.cli._common import quiet_imports as _quiet_imports
from mjx_imitation.errors import MjxImitationError

__all__ = ["COMMANDS", "build_parser", "main"]

COMMANDS = (play, bench, segment, train, report, export, view, render)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjx-imitation",
        description="Imitation learning of humanoid walking from KINECT-style demonstrations, in MJX.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv=None) -> int:
    _quiet_imports()
    _one_line_warnings()
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    parser = build_parser()
    args = parser.parse_args(argv)
    from mjx_imitation import xla_cpu

    xla_cpu.configure()  # before any JAX computation: the XLA:CPU LAPACK deadlock fix
    try:
        return args.func(args)
    except MjxImitationError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
