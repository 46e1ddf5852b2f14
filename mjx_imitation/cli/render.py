"""``mjx-imitation render``: a motion, a via-point file or a learned walk as an MP4 and a PNG strip."""

from __future__ import annotations

from pathlib import Path

from mjx_imitation import resources
from mjx_imitation.cli._common import (add_physics_args, check_number, check_output_file,
                                       check_outputs_not_inputs, check_physics_args, motion_file,
                                       output_errors, physics_from_args, plural)
from mjx_imitation.cli.segment import format_choices
from mjx_imitation.errors import UsageError

NAME = "render"

MAX_FRAMES = 50  # --frames: key frames in the PNG strip (RenderSettings.strip_frames)
MAX_FPS = 1000.0  # --fps: it divides the control rate as well
MAX_PIXELS = 4096  # --width, --height: pixels a side (4K video is 3840 x 2160)

_PHYSICS_OPTIONS = ("config", "timestep", "control_hz", "friction_scale", "gain_scale")


def add_parser(subparsers):
    from mjx_imitation.demonstrator.motions import motion_names

    p = subparsers.add_parser(
        NAME,
        help="render a motion, a via-point file, a training run's walk or a recording of a person "
        "as an MP4 and a PNG strip",
        description="Play SOURCE in MuJoCo C (the same playback as `play --engine mujoco`) and "
        "film it with MuJoCo's offscreen renderer: FILE.mp4 (H.264, real time) and, beside it, "
        "FILE.png, a strip of key frames labelled with their times. SOURCE is a repertoire motion "
        f"({', '.join(motion_names())}, ...), a via-point file (.yaml/.json, as `play` "
        "and `export` write them) or a training run directory (or DIR/checkpoints/<step>): then "
        "its learned walk, the run chosen as `export` chooses it (--run, default the best run: "
        "the highest E_M over the robustness set, or the highest final E_M). SOURCE may also be a recording of a person (any other file: the formats of "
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
                   "w_S=0.6,seed=0 (or index=<i>), as for export; default: the best run, as export picks it")
    p.add_argument("--seconds", type=float, metavar="S",
                   help="seconds to play (default: a walk's 10 steps, five cycles of another "
                   f"loop, or a motion to its end plus 2 s; at most {resources.SIM_MAX_SECONDS:g})")
    p.add_argument("--out", required=True, metavar="FILE.mp4", help="the video to write")
    p.add_argument("--no-png", action="store_true", help="do not write the PNG strip FILE.png")
    p.add_argument("--frames", type=int, default=6, metavar="N",
                   help=f"key frames in the PNG strip (default 6; at most {MAX_FRAMES})")
    p.add_argument("--fps", type=float, default=25.0,
                   help="video frames per second, a divisor of the control rate (default 25 "
                   f"at 50 Hz control: every other control step; at most {MAX_FPS:g})")
    p.add_argument("--width", type=int, default=640,
                   help=f"frame width in pixels (even; default 640; at most {MAX_PIXELS})")
    p.add_argument("--height", type=int, default=480,
                   help=f"frame height in pixels (even; default 480; at most {MAX_PIXELS})")
    add_physics_args(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from mjx_imitation.viz import render

    check_number("--seconds", args.seconds, above=0, maximum=resources.SIM_MAX_SECONDS, unit=" s",
                 note=f" ({resources.SIM_MAX_SECONDS / 3600:g} h)")
    check_number("--frames", args.frames, minimum=1, maximum=MAX_FRAMES, unit=" frames")
    check_number("--fps", args.fps, above=0, maximum=MAX_FPS, unit=" frames/s")
    check_number("--width", args.width, minimum=16, maximum=MAX_PIXELS, unit=" pixels")
    check_number("--height", args.height, minimum=16, maximum=MAX_PIXELS, unit=" pixels")
    check_physics_args(args)
    out = Path(args.out)
    strip = None if args.no_png else out.with_suffix(".png")
    check_outputs_not_inputs([("--out", out), ("--out's PNG strip", strip)], [motion_file(args.source), args.config])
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
    from mjx_imitation.viz import render, render_recording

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
