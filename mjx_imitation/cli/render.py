"""``mjx-imitation render``: a motion, a via-point file or a learned walk as an MP4 and a PNG strip."""

from __future__ import annotations

import math

from mjx_imitation.cli._common import (add_physics_args, check_output_file, output_errors,
                                       physics_from_args, plural)
from mjx_imitation.cli.segment import format_choices
from mjx_imitation.errors import UsageError

NAME = "render"

_PHYSICS_OPTIONS = ("config", "timestep", "control_hz", "friction_scale", "gain_scale")


def add_parser(subparsers):
    p = subparsers.add_parser(
        NAME,
        help="render a motion, a via-point file, a training run's walk or a recording of a person "
        "as an MP4 and a PNG strip",
        description="Play SOURCE in MuJoCo C (the same playback as `play --engine mujoco`) and "
        "film it with MuJoCo's offscreen renderer: FILE.mp4 (H.264, real time) and, beside it, "
        "FILE.png, a strip of key frames labelled with their times. SOURCE is a repertoire motion "
        "(stand, walk, bow, wave_right, wave_left, ...), a via-point file (.yaml/.json, as `play` "
        "and `export` write them) or a training run directory (or DIR/checkpoints/<step>): then "
        "its learned walk, the run chosen as `export` chooses it (--run, default the best final "
        "E_M). SOURCE may also be a recording of a person (any other file: the formats of "
        "`segment`): it is segmented, the robot plays each recognised motion in turn (holding its "
        "pose over unknown frames), and the person's skeleton is drawn beside it at the robot's "
        "size in the hip-centred frame the similarity compares (--no-skeleton: the robot only); "
        "each frame is labelled with the time, the label and its S. "
        "The camera follows the robot from its front right; the floor has 10 cm squares. "
        "Headless: without a display MUJOCO_GL is set to egl (GPU driver or Mesa) or osmesa, "
        "whichever library is installed; set MUJOCO_GL yourself to choose. A missing library is a "
        "one-line error saying what to install (Debian/Ubuntu: apt-get install -y libosmesa6, or "
        "libegl1 libgl1-mesa-dri). Prints one line: what was rendered, frames, distance walked, "
        "whether it fell, and the render speed.",
    )
    p.add_argument("source", metavar="MOTION|FILE|DIR",
                   help="repertoire motion name, via-point file, or train run directory")
    p.add_argument("--format", default="auto", choices=format_choices(),
                   help="for a recording: its format (default auto, detected from the content)")
    p.add_argument("--no-skeleton", action="store_true",
                   help="for a recording: the robot only, without the person beside it")
    p.add_argument("--run", metavar="SELECTOR",
                   help="for a run directory: w_S=<weight> or baseline, and seed=<n>, e.g. "
                   "w_S=0.6,seed=0 (or index=<i>), as for export; default: the best final E_M")
    p.add_argument("--seconds", type=float, metavar="S",
                   help="seconds to play (default: a walk's 10 steps, five cycles of another "
                   "loop, or a motion to its end plus 2 s)")
    p.add_argument("--out", required=True, metavar="FILE.mp4", help="the video to write")
    p.add_argument("--no-png", action="store_true", help="do not write the PNG strip FILE.png")
    p.add_argument("--frames", type=int, default=6, metavar="N",
                   help="key frames in the PNG strip (default 6)")
    p.add_argument("--fps", type=float, default=25.0,
                   help="video frames per second, a divisor of the control rate (default 25 "
                   "at 50 Hz control: every other control step)")
    p.add_argument("--width", type=int, default=640, help="frame width in pixels (even; default 640)")
    p.add_argument("--height", type=int, default=480, help="frame height in pixels (even; default 480)")
    add_physics_args(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from mjx_imitation import render

    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise UsageError(f"--seconds must be > 0, got {args.seconds}")
    if args.frames < 1:
        raise UsageError(f"--frames must be >= 1, got {args.frames}")
    physics_given = any(getattr(args, k) is not None for k in _PHYSICS_OPTIONS)
    settings = render.RenderSettings(width=args.width, height=args.height, fps=args.fps,
                                     strip_frames=args.frames)
    if render.is_recording(args.source):
        return _run_recording(args, settings, physics_from_args(args) if physics_given else None)
    if args.format != "auto" or args.no_skeleton:
        raise UsageError(f"--format and --no-skeleton apply to a recording; {args.source} is a "
                         "motion, a via-point file or a run directory")
    src, result = render.render(
        args.source,
        args.out,
        run=args.run,
        seconds=args.seconds,
        physics=physics_from_args(args) if physics_given else None,
        settings=settings,
        png=not args.no_png,
    )
    summary = result.summary
    chosen = f" ({src.how})" if src.how else ""
    png = f" and {result.png}" if result.png else ""
    speed = result.frames / result.render_seconds if result.render_seconds > 0 else float("nan")
    print(
        f"wrote {result.mp4}{png}: {src.label}{chosen}, {result.frames} frames at "
        f"{result.fps:g} fps ({(result.frames - 1) / result.fps:g} s); walked "
        f"{summary['distance_m']:.3f} m, {'fell' if summary['fell'] else 'did not fall'}; rendered at "
        f"{speed:.1f} frames/s ({settings.width}x{settings.height})"
    )
    return 0


def _run_recording(args, settings, physics) -> int:
    from mjx_imitation import render, render_recording

    if args.run is not None:
        raise UsageError(f"--run selects a run of a training run directory; {args.source} is a "
                         "recording")
    out = check_output_file(args.out, "--out", (".mp4",))
    with output_errors(str(out)):
        result = render_recording.render_recording(
            args.source, out, format=args.format, seconds=args.seconds,
            skeleton_beside=not args.no_skeleton, physics=physics, settings=settings,
            png=not args.no_png, backend=render.select_gl_backend())
    motions = [s["motion"] for s in result.segments]
    png = f" and {result.png}" if result.png else ""
    speed = result.frames / result.render_seconds if result.render_seconds > 0 else float("nan")
    print(f"wrote {result.mp4}{png}: {args.source}, {result.frames} frames at {result.fps:g} fps "
          f"({(result.frames - 1) / result.fps:g} s); {plural(len(motions), 'segment')} "
          f"({', '.join(motions) or 'none'}); rendered at {speed:.1f} frames/s "
          f"({settings.width}x{settings.height})")
    return 0
