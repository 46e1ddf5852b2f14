"""Helpers shared by the subcommands: JSON output, physics options, numbers in words."""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
from pathlib import Path

from mjx_imitation.errors import UsageError


def quiet_imports() -> None:
    """Keep MJX's start-up chatter off the user's screen.

    MJX tries to import the optional Warp backend and logs a failure on every start; that is not an
    error for us (we use MJX's JAX implementation).
    """
    logging.getLogger().setLevel(logging.ERROR)
    for name in ("mujoco", "mujoco.mjx", "absl"):
        logging.getLogger(name).setLevel(logging.ERROR)


def write_json(obj, path: str | None) -> None:
    """Print ``obj`` as JSON on stdout and, unless ``path`` is None or "-", write it there too."""
    text = json.dumps(obj, indent=2)
    if path and path != "-":
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text + "\n")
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
