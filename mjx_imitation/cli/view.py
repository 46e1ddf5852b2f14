"""``mjx-imitation view``: recordings, their segmentation and the robot, or a run, to rerun."""

from __future__ import annotations

import json
import sys

from mjx_imitation import resources
from mjx_imitation.cli import _signals
from mjx_imitation.cli._common import check_number, check_output_file, check_outputs_not_inputs, output_errors
from mjx_imitation.cli.segment import format_choices
from mjx_imitation.errors import ConfigError

NAME = "view"

MAX_ROBOT_SCALE = 100.0  # --robot-scale: times the robot's size (the default beside a person is 5)
MAX_ROBOT_OFFSET_M = 100.0  # --robot-offset: metres either way between the human and the robot


def add_parser(subparsers):
    from mjx_imitation import viz  # the default robot offset shown in --help

    offset = viz.DEFAULT_ROBOT_OFFSET_M
    p = subparsers.add_parser(
        NAME,
        help="log recordings, their segmentation and the robot, or a training run, to rerun",
        description="Log each input to rerun (a .rrd file, a running viewer, a served "
        "recording, a spawned viewer: one or several), under /<name>: for a "
        "recording FILE the human skeleton (16 joints, 11 links) on the file's clock "
        "(timeline file_time), the segmentation (label as state changes, each module's "
        "similarity S, period and phase as time series; the demonstrator's ground truth when a "
        "<stem>.labels.json lies beside it) and the robot (its MJCF boxes, capsules and spheres, "
        "body poses from MuJoCo) playing each recognised motion beside the human, drawn "
        "--robot-scale times its size; for a training run DIR the learning curves per w_S "
        "(distance, cumulative falls, E_M, S per update; timeline update) and the best walk of "
        "each group replayed (timeline sim_time). Open the file with `rerun FILE.rrd`. Prints a "
        "JSON summary (rrd, spawned, connected, served, inputs with their entity prefixes).",
    )
    p.add_argument("inputs", nargs="+", metavar="DIR|FILE",
                   help="recording file(s) and/or training run directories")
    sinks = p.add_argument_group(
        "where the recording goes (one or several; as rerun's own scripts offer them)")
    sinks.add_argument("--save", metavar="FILE.rrd", help="write the rerun recording to this file")
    sinks.add_argument("--connect", nargs="?", const="", default=None, metavar="ADDR",
                       help="stream to a running rerun viewer: PORT, HOST:PORT or its gRPC URL "
                       "(default rerun's, rerun+http://127.0.0.1:9876/proxy; put --connect after "
                       "the inputs when ADDR is left out)")
    sinks.add_argument("--serve", action="store_true",
                       help="host the recording here over gRPC (port 9876, or a free one) with a "
                       "web viewer (port 9090, or a free one), and keep serving until Ctrl-C; the "
                       "URLs are printed on stderr")
    sinks.add_argument("--spawn", action="store_true",
                       help="also open the rerun viewer (needs a display)")
    p.add_argument("--format", default="auto", choices=format_choices(),
                   help="recording file format (default: detected from the content)")
    p.add_argument("--robot-scale", type=float, default=None,
                   help="draw the robot this many times its size (default 5 beside a recording, "
                   f"so the 0.34 m robot is about a person's height; 1 for a run; at most {MAX_ROBOT_SCALE:g})")
    p.add_argument("--robot-offset", type=float, default=offset, metavar="M",
                   help="metres between the human and the robot "
                   f"(default {offset:g}; at most {MAX_ROBOT_OFFSET_M:g} either way)")
    p.add_argument("--seconds", type=float, default=None,
                   help="run directories: seconds each best walk plays (default: one trial; at most "
                   f"{resources.SIM_MAX_SECONDS:g})")
    p.add_argument("--no-robot", action="store_true", help="do not simulate or draw the robot")
    p.add_argument("--no-segmentation", action="store_true",
                   help="recordings: log the skeleton only (no segmentation, no robot)")
    p.add_argument("--no-blueprint", action="store_true",
                   help="let the viewer choose its own layout")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)
    return p


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _hold(served: dict) -> None:
    """--serve: everything is logged; serve it until Ctrl-C (SIGTERM too), said on stderr."""
    _signals.hold_until_interrupted(served, _say)


def run(args) -> int:
    """Log the inputs, print a JSON summary; user errors raise."""
    from mjx_imitation import viz

    # no sink, --spawn without a display, a bad --connect address, --spawn with --connect to the
    # spawned viewer: viz.save refuses them (viz.check_sinks) before any work
    check_number("--robot-scale", args.robot_scale, above=0, maximum=MAX_ROBOT_SCALE, unit=" times",
                 error=ConfigError)
    check_number("--robot-offset", args.robot_offset, minimum=-MAX_ROBOT_OFFSET_M,
                 maximum=MAX_ROBOT_OFFSET_M, unit=" m", error=ConfigError)
    check_number("--seconds", args.seconds, above=0, maximum=resources.SIM_MAX_SECONDS, unit=" s",
                 note=f" ({resources.SIM_MAX_SECONDS / 3600:g} h)", error=ConfigError)
    check_outputs_not_inputs([("--save", args.save)], args.inputs)
    progress = None if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    save = None if args.save is None else check_output_file(args.save, "--save", (".rrd",))
    # viz.save writes the .rrd whole or not at all (a temporary beside it, renamed once complete)
    with output_errors(str(save) if save else "--save"):
        result = viz.save(
            args.inputs, save, spawn=args.spawn, blueprint=not args.no_blueprint,
            format=args.format, robot=not args.no_robot, robot_scale=args.robot_scale,
            robot_offset_m=args.robot_offset, seconds=args.seconds,
            segmentation=False if args.no_segmentation else None, progress=progress,
            connect=args.connect, serve=args.serve, hold=_hold,
        )
    print(json.dumps(result, indent=2))
    return 0
