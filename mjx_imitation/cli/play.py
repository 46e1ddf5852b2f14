"""``mjx-imitation play``: a repertoire motion or a via-point file on the simulated robot."""

from __future__ import annotations

import sys

from mjx_imitation import resources
from mjx_imitation.cli._common import (add_physics_args, check_number, check_output_file,
                                       check_outputs_not_inputs, check_physics_args, motion_file,
                                       physics_from_args, write_json)
from mjx_imitation.errors import UsageError

NAME = "play"

MAX_STEPS = 10_000  # --steps: walking steps (10,000 of the stock walk last 83 simulated minutes)


def add_parser(subparsers):
    from mjx_imitation.demonstrator.motions import motion_names

    p = subparsers.add_parser(
        NAME,
        help="play a repertoire motion or a via-point file on the simulated robot",
        description=f"Play a motion ({', '.join(motion_names())}, or a via-point file) "
        "from its first via-point's pose and report what the robot did as JSON: motion, engine, "
        "sim_seconds, distance_m, heading_deg, fell, steps (walking steps taken; null if not a walk). "
        "The MJX engine compiles its rollout first (about a minute on CPU) and says so on stderr.",
    )
    p.add_argument("motion", help="repertoire motion name or path to a .yaml/.json via-point file")
    p.add_argument("--steps", type=int, help="walking steps to play (walks; default: an exported "
                   f"walk's own trial length, metadata.trial, else 10; at most {MAX_STEPS})")
    p.add_argument("--seconds", type=float, help="seconds to simulate (overrides --steps; at most "
                   f"{resources.SIM_MAX_SECONDS:g}, {resources.SIM_MAX_SECONDS / 3600:g} h)")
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
    check_number("--steps", args.steps, minimum=1, maximum=MAX_STEPS, unit=" walking steps")
    check_number("--seconds", args.seconds, above=0, maximum=resources.SIM_MAX_SECONDS, unit=" s",
                 note=f" ({resources.SIM_MAX_SECONDS / 3600:g} h)")
    check_physics_args(args)
    check_outputs_not_inputs([("--json", args.json)], [motion_file(args.motion), args.config])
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
