"""``mjx-imitation play``: a repertoire motion or a via-point file on the simulated robot."""

from __future__ import annotations

import sys

from mjx_imitation.cli._common import add_physics_args, check_output_file, physics_from_args, write_json
from mjx_imitation.errors import UsageError

NAME = "play"


def add_parser(subparsers):
    p = subparsers.add_parser(
        NAME,
        help="play a repertoire motion or a via-point file on the simulated robot",
        description="Play a motion (stand, walk, bow, wave_right, wave_left, or a via-point file) "
        "from its first via-point's pose and report what the robot did as JSON: motion, engine, "
        "sim_seconds, distance_m, heading_deg, fell, steps (walking steps taken; null if not a walk). "
        "The MJX engine compiles its rollout first (about a minute on CPU) and says so on stderr.",
    )
    p.add_argument("motion", help="repertoire motion name or path to a .yaml/.json via-point file")
    p.add_argument("--steps", type=int, help="walking steps to play (walks; default: an exported "
                   "walk's own trial length, metadata.trial, else 10)")
    p.add_argument("--seconds", type=float, help="seconds to simulate (overrides --steps)")
    p.add_argument("--engine", choices=("mjx", "mujoco"), default="mjx",
                   help="mjx (JAX, jitted; default) or mujoco (MuJoCo C, the training engine's trial)")
    p.add_argument("--json", metavar="OUT", help="also write the JSON to this file")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines on stderr (the MJX engine's compile notice)")
    add_physics_args(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from mjx_imitation import playback

    if args.steps is not None and args.seconds is not None:
        raise UsageError("give --steps or --seconds, not both")
    if args.steps is not None and args.steps < 1:
        raise UsageError(f"--steps must be >= 1, got {args.steps}")
    if args.seconds is not None and not args.seconds > 0:
        raise UsageError(f"--seconds must be > 0, got {args.seconds}")
    if args.json and args.json != "-":
        check_output_file(args.json, "--json")  # before the simulation, not after it
    result = playback.play(
        args.motion,
        steps=args.steps,
        seconds=args.seconds,
        engine=args.engine,
        physics=physics_from_args(args),
        progress=None if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True)),
    )
    write_json(result, args.json)
    return 0
