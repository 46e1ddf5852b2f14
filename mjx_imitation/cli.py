"""The ``mjx-imitation`` command: subcommands, each with --help.

Errors a user can cause (bad files, bad values) are printed as one line, ``error: ...``, with exit
code 2 and no traceback; JSON outputs follow the interfaces in the README.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path


def _quiet_imports() -> None:
    # MJX tries to import the optional Warp backend and logs a failure on every start; that is
    # not an error for us (we use MJX's JAX implementation), so keep it off the user's screen.
    logging.getLogger().setLevel(logging.ERROR)
    for name in ("mujoco", "mujoco.mjx", "absl"):
        logging.getLogger(name).setLevel(logging.ERROR)


def _write_json(obj, path: str | None) -> None:
    text = json.dumps(obj, indent=2)
    if path and path != "-":
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text + "\n")
    print(text)


def _physics_from_args(args):
    from mjx_imitation import robot

    base = robot.PhysicsConfig.from_file(args.config) if args.config else robot.PhysicsConfig()
    overrides = {
        "timestep": args.timestep,
        "control_hz": args.control_hz,
        "friction_scale": args.friction_scale,
        "gain_scale": args.gain_scale,
    }
    import dataclasses

    return dataclasses.replace(base, **{k: v for k, v in overrides.items() if v is not None})


def _add_physics_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("physics (defaults: configs/physics.yaml = mjx_imitation.robot.PhysicsConfig)")
    g.add_argument("--config", metavar="YAML", help="read the physics: section of this config file")
    g.add_argument("--timestep", type=float, help="physics step in seconds (default 0.005)")
    g.add_argument("--control-hz", type=float, help="servo update rate in Hz (default 50)")
    g.add_argument("--friction-scale", type=float, help="scale floor/sole friction (default 1)")
    g.add_argument("--gain-scale", type=float, help="scale servo gains (default 1)")


def cmd_play(args) -> int:
    from mjx_imitation import playback

    if args.steps is not None and args.seconds is not None:
        raise _UsageError("give --steps or --seconds, not both")
    if args.steps is not None and args.steps < 1:
        raise _UsageError(f"--steps must be >= 1, got {args.steps}")
    if args.seconds is not None and not args.seconds > 0:
        raise _UsageError(f"--seconds must be > 0, got {args.seconds}")
    result = playback.play(
        args.motion,
        steps=args.steps,
        seconds=args.seconds,
        engine=args.engine,
        physics=_physics_from_args(args),
    )
    _write_json(result, args.json)
    return 0


def cmd_bench(args) -> int:
    from mjx_imitation import bench

    if args.batch < 1:
        raise _UsageError(f"--batch must be >= 1, got {args.batch}")
    progress = (lambda msg: print(msg, file=sys.stderr)) if not args.quiet else (lambda msg: None)
    result = bench.run(
        batch=args.batch,
        seconds=args.seconds,
        physics=_physics_from_args(args),
        mujoco_c=not args.no_mujoco_c,
        progress=progress,
    )
    _write_json(result, args.json)
    return 0


def cmd_segment(args) -> int:
    from mjx_imitation import mocap, segmentation
    from mjx_imitation.errors import InputFileError

    files = [Path(f) for f in args.files]
    for f in files:
        if not f.exists():
            raise InputFileError(f, "no such file")
        if f.is_dir():
            raise InputFileError(f, "is a directory, not a recording")
    if args.out_dir and len({f.stem for f in files}) < len(files):
        raise _UsageError("--out-dir needs input files with distinct stems")
    progress = len(files) > 1 and not args.quiet
    repertoire = segmentation.build_repertoire()
    config = segmentation.SegmentationConfig()
    docs, results = {}, []
    for i, f in enumerate(files):
        rec = mocap.read(f, args.format)
        res = segmentation.segment_recording(rec, repertoire, config)
        doc = res.to_json()
        docs[str(f)] = doc
        results.append(res)
        if args.out_dir:
            out = Path(args.out_dir) / f"{f.stem}.json"
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(doc, indent=2) + "\n")
        if progress:
            print(f"[{i + 1}/{len(files)}] {f}: {len(res.segments)} segments", file=sys.stderr)
    if args.plot:
        from mjx_imitation import plots

        plots.plot_segmentation(results, args.plot)
    if len(files) == 1:
        obj = docs[str(files[0])]
    elif args.by_file:
        obj = docs
    else:
        obj = [dict(file=str(f), **docs[str(f)]) for f in files]
    if args.json or not args.out_dir:
        _write_json(obj, args.json)
    return 0


class _UsageError(Exception):
    pass


def cmd_train(args) -> int:
    from mjx_imitation import train

    devices = None
    if args.devices is not None:
        devices = args.devices if args.devices == "all" else _int_arg("--devices", args.devices)
    overrides = list(args.set or [])
    if devices is not None:
        overrides.append(f"devices={devices}")
    train.train(args.config, args.out, overrides=overrides, resume=args.resume,
                write_report=not args.no_report)
    print(f"run directory: {args.out} (metrics.json, report.md, checkpoints/)")
    return 0


def cmd_report(args) -> int:
    from mjx_imitation import report

    path = report.write_report(args.dir)
    print(f"wrote {path}")
    return 0


def _int_arg(name: str, text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise _UsageError(f"{name}: expected a number or 'all', got {text!r}") from None
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjx-imitation",
        description="Imitation learning of humanoid walking from KINECT-style demonstrations, in MJX.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser(
        "play",
        help="play a repertoire motion or a via-point file on the simulated robot",
        description="Play a motion (stand, walk, bow, wave_right, wave_left, or a via-point file) "
        "from its first via-point's pose and report what the robot did as JSON: motion, engine, "
        "sim_seconds, distance_m, heading_deg, fell, steps (walking steps taken; null if not a walk).",
    )
    p.add_argument("motion", help="repertoire motion name or path to a .yaml/.json via-point file")
    p.add_argument("--steps", type=int, help="walking steps to play (walks; default 10)")
    p.add_argument("--seconds", type=float, help="seconds to simulate (overrides --steps)")
    p.add_argument("--engine", choices=("mjx", "mujoco"), default="mjx",
                   help="mjx (JAX, jitted; default) or mujoco (MuJoCo C, mj_step)")
    p.add_argument("--json", metavar="OUT", help="also write the JSON to this file")
    _add_physics_args(p)
    p.set_defaults(func=cmd_play)

    p = sub.add_parser(
        "bench",
        help="physics steps per second: plain mjx.step, via-point playback, MuJoCo C",
        description="Measure physics steps/s of plain vmapped mjx.step, of the batched via-point "
        "playback at the same batch, and of mujoco.rollout on all host cores, on the stock walk. "
        "JSON: device, batch, mjx_step_sps, playback_sps, mujoco_c_sps.",
    )
    p.add_argument("--batch", type=int, default=32, help="rollouts at once (default 32)")
    p.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per rollout (default 1)")
    p.add_argument("--no-mujoco-c", action="store_true", help="skip the MuJoCo C measurement")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", metavar="OUT", help="also write the JSON to this file")
    _add_physics_args(p)
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser(
        "segment",
        help="recognise and segment recordings of people against the robot's repertoire",
        description="Label every frame of each recording with the most similar repertoire "
        "motion (paper Sec. 3) and print JSON: frames [{time, label, similarity}], segments "
        "[{motion, start, end, similarity, period, phase}] (period/phase null for non-periodic "
        "motions; times in seconds on the file's clock) and repertoire [names]. One file: that "
        "object. Several files: a list of those objects, each with a leading \"file\" key "
        "(or, with --by-file, one object {file: object}). With --out-dir, DIR/<file stem>.json "
        "for each input (then stdout only when --json is given).",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="recording(s)")
    p.add_argument("--format", default="auto",
                   choices=("auto", "utkinect", "msr3d", "msrc12", "ntu", "bvh", "native"),
                   help="file format (default: detected from the content)")
    p.add_argument("--json", metavar="OUT", help="also write the JSON to this file")
    p.add_argument("--out-dir", metavar="DIR", help="write DIR/<file stem>.json for each input")
    p.add_argument("--by-file", action="store_true",
                   help="several files: one JSON object keyed by file instead of a list")
    p.add_argument("--plot", metavar="PNG",
                   help="draw labels, similarity of every module, period and phase over time")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=cmd_segment)

    p = sub.add_parser(
        "train",
        help="learn the walk by the Kohl & Stone policy gradient, the whole w_S sweep at once",
        description="Run a config-driven training launch (configs/paper.yaml: the paper's sweep; "
        "configs/quick.yaml: a small one for 2 CPU cores). DIR receives config.yaml (resolved), "
        "orbax checkpoints, metrics.json and report.md with the figures. A killed run continues "
        "with --resume and ends exactly as an uninterrupted one.",
    )
    p.add_argument("config", help="YAML config file")
    p.add_argument("--out", required=True, metavar="DIR", help="run directory")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a config value, e.g. --set learning.num_policies=20 (repeatable)")
    p.add_argument("--resume", action="store_true", help="continue the run in DIR from its last checkpoint")
    p.add_argument("--devices", metavar="N|all", help="devices to shard the sweep over (default 1)")
    p.add_argument("--no-report", action="store_true", help="do not draw the report at the end")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser(
        "report",
        help="draw the learning figures (paper Figs. 11-14) and report.md for a run directory",
        description="Read DIR/metrics.json and write the figures (distance, cumulative falls, E_M, "
        "S during learning, mean over runs, one curve per w_S and the baseline) and report.md.",
    )
    p.add_argument("dir", metavar="DIR", help="a train run directory")
    p.set_defaults(func=cmd_report)

    from mjx_imitation import export, viz  # their own subcommands (heavy imports stay inside them)

    export.add_parser(sub)
    viz.add_parser(sub)
    return parser


def main(argv=None) -> int:
    _quiet_imports()
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    parser = build_parser()
    args = parser.parse_args(argv)
    from mjx_imitation.errors import MjxImitationError

    try:
        return args.func(args)
    except (MjxImitationError, _UsageError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
