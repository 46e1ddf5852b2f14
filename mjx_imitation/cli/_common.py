"""Helpers shared by the subcommands: output paths checked before the work (never one of the
command's inputs) and written whole, numeric options checked against stated limits, JSON output,
one-line warnings, physics options, numbers in words."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import math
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


def motion_file(motion) -> Path | None:
    """The file a motion argument reads: the path itself when it exists, else the packaged
    repertoire file of that name (``walk`` -> assets/motions/walk.yaml); None when neither."""
    from mjx_imitation import package_data

    p = Path(motion)
    if p.exists():
        return p
    if len(p.parts) == 1 and not p.suffix:
        for suffix in (".yaml", ".yml", ".json"):
            candidate = package_data.motions_dir() / f"{motion}{suffix}"
            if candidate.exists():
                return candidate
    return None


def _run_dir_reads(path: Path) -> tuple[list[Path], list[Path]]:
    """What a command reads of the training run that the directory ``path`` (a run directory,
    DIR/checkpoints or DIR/checkpoints/<step>) belongs to: (its files, the folders it reads
    whole)."""
    from mjx_imitation import rundir

    root = path
    if root.name.isdigit() and root.parent.name == rundir.CHECKPOINT_DIR:
        root = root.parent.parent
    elif root.name == rundir.CHECKPOINT_DIR:
        root = root.parent
    stem = Path(rundir.DEMONSTRATION_FILE).stem
    files = [root / rundir.CONFIG_FILE, root / rundir.METRICS_FILE, root / rundir.DEMONSTRATION_FILE,
             root / f"{stem}.csv", root / f"{stem}.labels.json"]
    return files, [root / rundir.CHECKPOINT_DIR]


def _same_file(a: str, b: str) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)  # hard links
    except OSError:
        return False


def check_outputs_not_inputs(outputs, inputs) -> None:
    """Refuse, before anything is read or written, an output that is one of the command's inputs.

    ``outputs``: (option, path) pairs; a path None or "-" (stdout) is skipped. ``inputs``: paths
    the command reads (None skipped): files, or directories of a training run, whose files and
    checkpoints count as its inputs. An output is an input when both resolve to the same file
    (os.path.realpath, following symbolic links; os.path.samefile for hard links), or when it lies
    in a run's checkpoints. Raises OutputError naming the option, the output and the input.
    """
    files: list[Path] = []
    folders: list[Path] = []
    for item in inputs:
        if item is None:
            continue
        p = Path(item)
        if p.is_dir():
            run_files, run_folders = _run_dir_reads(p)
            files += run_files
            folders += run_folders
        else:
            files.append(p)
    for option, out in outputs:
        if out is None or str(out) == "-":
            continue
        real = os.path.realpath(out)
        for f in files:
            if _same_file(str(out), str(f)):
                how = "is" if os.path.abspath(out) == os.path.abspath(f) else "resolves to"
                raise OutputError(f"{option} {out}: {how} the input {f}; an output never overwrites an "
                                  "input (write it elsewhere)")
        for d in folders:
            top = os.path.realpath(d)
            if real == top or real.startswith(top + os.sep):
                raise OutputError(f"{option} {out}: lies in {d}, which this command reads (write it "
                                  "elsewhere)")


def _fmt(x) -> str:
    return f"{x:.10g}" if isinstance(x, float) else str(x)


def check_number(option: str, value, *, minimum=None, above=None, maximum=None, unit: str = "",
                 note: str = "", error=UsageError):
    """A numeric command-line option, checked before any work: a finite number, ``>= minimum`` or
    ``> above``, and ``<= maximum``. None (the option not given) is returned as is. Raises
    ``error`` (UsageError) in one line naming the option, the value and the limit it breaks, e.g.
    ``--seconds must be at most 21600 s (6 h), got 1e+12``; ``unit`` (" s") and ``note``
    (" (6 h)") follow the limit."""
    if value is None:
        return None
    low = above if above is not None else minimum
    if isinstance(value, float) and not math.isfinite(value):
        if low is not None and maximum is not None:
            span = f" in {'(' if above is not None else '['}{_fmt(low)}, {_fmt(maximum)}]{unit}"
        elif low is not None:
            span = f" {'>' if above is not None else '>='} {_fmt(low)}"
        else:
            span = f" <= {_fmt(maximum)}{unit}" if maximum is not None else ""
        raise error(f"{option} must be a finite number{span}, got {value}")
    if above is not None and not value > above:
        raise error(f"{option} must be > {_fmt(above)}, got {value}")
    if minimum is not None and value < minimum:
        raise error(f"{option} must be >= {_fmt(minimum)}, got {value}")
    if maximum is not None and value > maximum:
        raise error(f"{option} must be at most {_fmt(maximum)}{unit}{note}, got {value}")
    return value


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


def write_json(obj, path: str | None, *, echo: bool = True) -> None:
    """Print ``obj`` as JSON on stdout and, unless ``path`` is None or "-", write it there too
    (atomically: :func:`write_text_atomic`). ``echo=False``: only the file (the benchmarks that
    print a summary of their own instead); "-" still means stdout."""
    text = json.dumps(obj, indent=2)
    if path and path != "-":
        write_text_atomic(path, text + "\n")
    if echo or path == "-":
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


# The physics options' ranges: the timestep's is PhysicsConfig's own; the servo rate at most one
# update per physics step at the shortest timestep; the scales as the robustness set's.
TIMESTEP_MIN_S, TIMESTEP_MAX_S = 1e-4, 0.02
CONTROL_HZ_MAX = 10_000.0
SCALE_MAX = 20.0


def add_physics_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("physics (defaults: configs/physics.yaml = mjx_imitation.robot.PhysicsConfig)")
    g.add_argument("--config", metavar="YAML", help="read the physics: section of this config file")
    g.add_argument("--timestep", type=float, help=f"physics step in seconds (default 0.005; "
                   f"{TIMESTEP_MIN_S:g} to {TIMESTEP_MAX_S:g})")
    g.add_argument("--control-hz", type=float, help=f"servo update rate in Hz (default 50; at most "
                   f"{CONTROL_HZ_MAX:g}, dividing 1/timestep)")
    g.add_argument("--friction-scale", type=float, help=f"scale floor/sole friction (default 1; "
                   f"at most {SCALE_MAX:g})")
    g.add_argument("--gain-scale", type=float, help=f"scale servo gains (default 1; at most {SCALE_MAX:g})")


def check_physics_args(args) -> None:
    """The physics options' values (:func:`check_number`); those not given are skipped."""
    check_number("--timestep", args.timestep, minimum=TIMESTEP_MIN_S, maximum=TIMESTEP_MAX_S, unit=" s")
    check_number("--control-hz", args.control_hz, above=0, maximum=CONTROL_HZ_MAX, unit=" Hz")
    check_number("--friction-scale", args.friction_scale, above=0, maximum=SCALE_MAX)
    check_number("--gain-scale", args.gain_scale, above=0, maximum=SCALE_MAX)


def physics_from_args(args):
    """The PhysicsConfig of ``--config`` (or the defaults) with the command line's overrides,
    each checked (:func:`check_physics_args`) before the config file is read."""
    from mjx_imitation import robot

    check_physics_args(args)
    base = robot.PhysicsConfig.from_file(args.config) if args.config else robot.PhysicsConfig()
    overrides = {
        "timestep": args.timestep,
        "control_hz": args.control_hz,
        "friction_scale": args.friction_scale,
        "gain_scale": args.gain_scale,
    }
    return dataclasses.replace(base, **{k: v for k, v in overrides.items() if v is not None})
