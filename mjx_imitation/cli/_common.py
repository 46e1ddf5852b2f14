"""Helpers shared by the subcommands: output paths checked before the work and written whole,
JSON output, one-line warnings, physics options, numbers in words."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import os
import sys
import tempfile
import warnings
from pathlib import Path

from mjx_imitation.errors import ConfigError, InputWarning, OutputError, UsageError


def quiet_imports() -> None:
    """Keep MJX's start-up chatter off the user's screen.

    MJX tries to import the optional Warp backend and logs a failure on every start; that is not an
    error for us (we use MJX's JAX implementation).
    """
    logging.getLogger().setLevel(logging.ERROR)
    for name in ("mujoco", "mujoco.mjx", "absl"):
        logging.getLogger(name).setLevel(logging.ERROR)


def one_line_warnings() -> None:
    """Show :class:`~mjx_imitation.errors.InputWarning` as one line, ``warning: message``, on
    stderr (Python's default adds the file, line and source of the warnings.warn call)."""
    previous = warnings.showwarning
    if getattr(previous, "one_line", False):  # main() may run many times in one process
        return

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, InputWarning):
            print(f"warning: {message}", file=file or sys.stderr, flush=True)
        else:
            previous(message, category, filename, lineno, file, line)

    show.one_line = True
    warnings.showwarning = show


def _first_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe(directory: Path, option: str, path: Path) -> None:
    """Create and remove a file in ``directory`` (os.access says yes to root on a read-only mount)."""
    try:
        fd, name = tempfile.mkstemp(prefix=".mjx-imitation-probe-", dir=directory)
        os.close(fd)
        os.unlink(name)
    except OSError as err:
        raise OutputError(f"{option} {path}: cannot write in {directory}: {err.strerror or err}") from None


def check_output_file(path, option: str, suffixes: tuple[str, ...] | None = None) -> Path:
    """Refuse an output file before the work starts: a suffix not in ``suffixes`` (when given), a
    directory, something that is not a regular file (/dev/full), a parent that is a file or cannot
    be written. Missing parents are fine (they are made when writing). Returns the path."""
    p = Path(path)
    if suffixes and p.suffix.lower() not in suffixes:
        # a wrong option value, not a place that cannot be written: the user's config is at fault
        raise ConfigError(f"{option} {p}: expected a file name ending in {' or '.join(suffixes)}")
    if p.is_dir():
        raise OutputError(f"{option} {p}: is a directory (expected a file name)")
    if p.exists() and not p.is_file():
        raise OutputError(f"{option} {p}: exists and is not a regular file")
    base = _first_existing(p.parent)
    if not base.is_dir():
        raise OutputError(f"{option} {p}: {base} is not a directory")
    _probe(base, option, p)
    return p


def check_output_dir(path, option: str) -> Path:
    """Refuse an output directory before the work starts: a file there, a parent that is a file or
    cannot be written. Returns the path."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{option} {p}: exists and is not a directory")
    base = _first_existing(p)
    if not base.is_dir():
        raise OutputError(f"{option} {p}: {base} is not a directory")
    _probe(base, option, p)
    return p


@contextlib.contextmanager
def output_errors(what: str):
    """Turn an OSError of the work inside (writing outputs, mostly: a full disk, a directory gone)
    into a one-line OutputError naming the file (or ``what``) and the reason."""
    try:
        yield
    except OSError as err:
        raise OutputError(f"{err.filename or what}: {err.strerror or err}") from None


def write_text_atomic(path, text: str) -> None:
    """:func:`mjx_imitation.rundir.write_text_atomic` (whole or not at all, no temporary left on
    failure), parents made first; an OSError becomes an OutputError naming ``path``."""
    from mjx_imitation import rundir

    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        rundir.write_text_atomic(path, text)
    except OSError as err:
        raise OutputError(f"{path}: cannot write: {err.strerror or err}") from None


def write_json(obj, path: str | None) -> None:
    """Print ``obj`` as JSON on stdout and, unless ``path`` is None or "-", write it there too
    (atomically: :func:`write_text_atomic`)."""
    text = json.dumps(obj, indent=2)
    if path and path != "-":
        write_text_atomic(path, text + "\n")
    print(text)


def plural(n: int, noun: str, plural_form: str | None = None) -> str:
    """``plural(1, "run")`` -> "1 run", ``plural(3, "run")`` -> "3 runs"."""
    return f"{n} {noun if n == 1 else (plural_form or noun + 's')}"


def int_arg(name: str, text: str) -> int:
    """``text`` as an integer, or a UsageError naming the option ``name``."""
    try:
        return int(text)
    except ValueError:
        raise UsageError(f"{name}: expected a number or 'all', got {text!r}") from None


def add_physics_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("physics (defaults: configs/physics.yaml = mjx_imitation.robot.PhysicsConfig)")
    g.add_argument("--config", metavar="YAML", help="read the physics: section of this config file")
    g.add_argument("--timestep", type=float, help="physics step in seconds (default 0.005)")
    g.add_argument("--control-hz", type=float, help="servo update rate in Hz (default 50)")
    g.add_argument("--friction-scale", type=float, help="scale floor/sole friction (default 1)")
    g.add_argument("--gain-scale", type=float, help="scale servo gains (default 1)")


def physics_from_args(args):
    """The PhysicsConfig of ``--config`` (or the defaults) with the command line's overrides."""
    from mjx_imitation import robot

    base = robot.PhysicsConfig.from_file(args.config) if args.config else robot.PhysicsConfig()
    overrides = {
        "timestep": args.timestep,
        "control_hz": args.control_hz,
        "friction_scale": args.friction_scale,
        "gain_scale": args.gain_scale,
    }
    return dataclasses.replace(base, **{k: v for k, v in overrides.items() if v is not None})
