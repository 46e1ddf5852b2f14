"""``mjx-imitation bench``: physics steps per second of MJX and of MuJoCo C."""

from __future__ import annotations

import sys

from mjx_imitation.cli._common import (add_physics_args, check_number, check_output_file,
                                       check_outputs_not_inputs, check_physics_args, physics_from_args,
                                       write_json)
from mjx_imitation.cli._terminal import StatusBar
from mjx_imitation.errors import UsageError
from mjx_imitation.progress import status_text

NAME = "bench"

MAX_BATCH = 1_000_000  # --batch: rollouts at once (the memory estimate may refuse fewer)
MAX_SECONDS = 3600.0  # --seconds: simulated seconds per rollout (1 h)


def add_parser(subparsers):
    p = subparsers.add_parser(
        NAME,
        help="physics steps per second: plain mjx.step, via-point playback, MuJoCo C",
        description="Measure physics steps/s of plain vmapped mjx.step, of the batched via-point "
        "playback at the same batch, of mujoco.rollout on the host's cores, and of the MuJoCo C "
        "training engine on the same trials, on the stock walk. JSON: device, batch, mjx_step_sps, "
        "playback_sps, mujoco_c_sps, c_engine_sps, c_engine_fraction_of_mujoco_c.",
    )
    p.add_argument("--batch", type=int, default=128, help=f"rollouts at once (default 128; at most {MAX_BATCH})")
    p.add_argument("--seconds", type=float, default=1.0,
                   help=f"simulated seconds per rollout (default 1; at most {MAX_SECONDS:g})")
    p.add_argument("--no-mujoco-c", action="store_true", help="skip the MuJoCo C measurements")
    p.add_argument("--no-mjx", action="store_true", help="skip the MJX measurements (no compilation)")
    p.add_argument("--threads", type=int, default=0,
                   help="MuJoCo C threads (default 0: one per core)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", metavar="OUT", help="also write the JSON to this file")
    add_physics_args(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from mjx_imitation import bench

    check_number("--batch", args.batch, minimum=1, maximum=MAX_BATCH, unit=" rollouts")
    check_number("--seconds", args.seconds, above=0, maximum=MAX_SECONDS, unit=" s",
                 note=f" ({MAX_SECONDS / 3600:g} h)")
    if not 0 <= args.threads <= 4096:
        raise UsageError(f"--threads must be 0 (one per core) or a thread count up to 4096, got {args.threads}")
    check_physics_args(args)
    check_outputs_not_inputs([("--json", args.json)], [args.config])
    if args.json and args.json != "-":
        check_output_file(args.json, "--json")  # before the measurement, not after it
    with StatusBar(enabled=False if args.quiet else None) as bar:  # a bar on a terminal only
        progress = (lambda msg: bar.line(msg, sys.stderr)) if not args.quiet else (lambda msg: None)
        result = bench.run(
            batch=args.batch,
            seconds=args.seconds,
            physics=physics_from_args(args),
            mujoco_c=not args.no_mujoco_c,
            mjx_phases=not args.no_mjx,
            threads=args.threads,
            progress=progress,
            status=lambda done, total, name, eta_s: bar.show(
                status_text(f"bench ({name})", done, total, eta_s)),
        )
    write_json(result, args.json)
    return 0
