"""``mjx-imitation segment``: label recordings of people with the robot's repertoire motions."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from mjx_imitation.cli._common import (check_number, check_output_dir, check_output_file,
                                       check_outputs_not_inputs, output_errors, plural,
                                       write_text_atomic)
from mjx_imitation.cli._terminal import StatusBar
from mjx_imitation.errors import InputFileError, MjxImitationError, UsageError
from mjx_imitation.progress import format_duration, remaining_s, status_text

NAME = "segment"


def format_choices() -> tuple[str, ...]:
    """--format's choices (segment, view): auto (by content), then every reader's format."""
    from mjx_imitation.mocap.auto import FORMATS

    return ("auto", *FORMATS)


def add_parser(subparsers):
    p = subparsers.add_parser(
        NAME,
        help="recognise and segment recordings of people against the robot's repertoire",
        description="Label every frame of each recording with the most similar repertoire "
        "motion (paper Sec. 3) and print JSON: frames [{time, label, similarity}], segments "
        "[{motion, start, end, similarity, period, phase}] (period/phase null for non-periodic "
        "motions; times in seconds on the file's clock) and repertoire [names]. One file: that "
        "object. Several files: a list of those objects, each with a leading \"file\" key "
        "(or, with --by-file, one object {file: object}). With --out-dir, DIR/<file stem>.json "
        "for each input (then stdout only when --json is given). Frames that no repertoire "
        "motion explains are labelled \"unknown\" (and form unknown segments). A clip shorter "
        "than one cycle (1 s) is labelled, with period null. With several files, a file that "
        "cannot be segmented is named with its reason on stderr (one line, error: FILE: ...; "
        "{file, error} in the JSON list) and the others are still written; the exit code is "
        "then 2. A recording is bounded (--max-frames, --max-span, --max-gap): a step of its "
        "clock longer than --max-gap is a gap, never interpolated across: refused, or with "
        "--gaps split the pieces between gaps are segmented separately (each labelled on the "
        "file's clock; \"pieces\": [{start, end}] in the JSON). Long recordings are segmented "
        "in windows, in bounded memory, with the labels of one pass.",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="recording(s)")
    p.add_argument("--format", default="auto", choices=format_choices(),
                   help="file format (default: detected from the content)")
    p.add_argument("--json", metavar="OUT", help="also write the JSON to this file")
    p.add_argument("--out-dir", metavar="DIR", help="write DIR/<file stem>.json for each input")
    p.add_argument("--by-file", action="store_true",
                   help="several files: one JSON object keyed by file instead of a list")
    p.add_argument("--plot", metavar="PNG",
                   help="draw labels, similarity of every module, period and phase over time")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    live = p.add_argument_group("live (mjx_imitation/segmentation/live.py)")
    live.add_argument("--live", action="store_true",
                      help="replay one recording frame by frame at its own clock through the "
                      "streaming segmenter: print each label change as it is decided, with its "
                      "latency; --json OUT then holds {file, live: {max_latency_s, mean_latency_s, "
                      "agreement_with_offline, ...}}")
    live.add_argument("--latency", type=float, metavar="S", default=None,
                      help="--live: the deadline of each label after its frame (default 0.35 s)")
    live.add_argument("--realtime", action="store_true",
                      help="--live: push each frame when the wall clock reaches its time and "
                      "measure latency on the wall clock (default: as fast as possible, latency = "
                      "decision time - frame time on the stream clock + compute time)")
    from mjx_imitation.mocap import limits

    g = p.add_argument_group("bounds of a recording (mjx_imitation/mocap/limits.py)")
    g.add_argument("--gaps", default="refuse", choices=limits.GAP_CHOICES,
                   help="a clock gap (a step longer than --max-gap): refuse the file (default), or "
                   "split it there and segment the pieces separately")
    g.add_argument("--max-gap", type=float, metavar="S", default=limits.MAX_CLOCK_GAP_S,
                   help=f"longest step of a recording's clock that is not a gap (default "
                   f"{limits.MAX_CLOCK_GAP_S:g} s; shorter tracking gaps are masked, not labelled)")
    g.add_argument("--max-span", type=float, metavar="S", default=limits.MAX_SPAN_S,
                   help=f"longest span from first to last frame, of a recording or a piece "
                   f"(default {limits.MAX_SPAN_S:g} s = {limits.MAX_SPAN_S / 3600:g} h)")
    g.add_argument("--max-frames", type=int, metavar="N", default=limits.MAX_FRAMES,
                   help=f"most frames a recording file may hold (default {limits.MAX_FRAMES})")
    p.set_defaults(func=run)
    return p


def _segment_one(path: Path, fmt: str, repertoire, config, gaps: str = "refuse", limits=None):
    """One file's SegmentationResult, or the MjxImitationError that refuses it."""
    from mjx_imitation import mocap, segmentation

    if not path.exists():
        raise InputFileError(path, "no such file")
    if path.is_dir():
        raise InputFileError(path, "is a directory, not a recording")
    return segmentation.segment_recording(mocap.read(path, fmt, limits=limits), repertoire, config,
                                          gaps=gaps, limits=limits)


def _limits(args):
    """The RecordingLimits of the bound options (each checked: a finite number > 0)."""
    from mjx_imitation.mocap.limits import RecordingLimits

    check_number("--max-gap", args.max_gap, above=0, unit=" s")
    check_number("--max-span", args.max_span, above=0, unit=" s")
    check_number("--max-frames", args.max_frames, minimum=1)
    return RecordingLimits(max_frames=args.max_frames, max_span_s=args.max_span,
                           max_clock_gap_s=args.max_gap)


def run(args) -> int:
    from mjx_imitation import segmentation
    from mjx_imitation.segmentation import segments

    limits = _limits(args)
    files = [Path(f) for f in args.files]
    if args.live or args.realtime or args.latency is not None:
        return _run_live(args, files, limits)
    if args.out_dir and len({f.stem for f in files}) < len(files):
        raise UsageError("--out-dir needs input files with distinct stems")
    # outputs are checked before the work, not after it, and none may be an input
    outputs = [("--json", args.json), ("--plot", args.plot)]
    if args.out_dir:
        outputs += [("--out-dir", Path(args.out_dir) / f"{f.stem}.json") for f in files]
    check_outputs_not_inputs(outputs, files)
    if args.json:
        check_output_file(args.json, "--json")
    if args.plot:
        check_output_file(args.plot, "--plot", (".png", ".pdf", ".svg"))
    if args.out_dir:
        check_output_dir(args.out_dir, "--out-dir")
    progress = len(files) > 1 and not args.quiet
    repertoire = segmentation.build_repertoire()
    config = segmentation.SegmentationConfig()
    docs, results, refused = {}, [], {}
    file_seconds: list[float] = []  # per file, for the ETA (the first holds the compile)
    with StatusBar(enabled=False if not progress else None) as status:
        for i, f in enumerate(files):
            started = time.perf_counter()
            try:
                res = _segment_one(f, args.format, repertoire, config, args.gaps, limits)
            except MjxImitationError as err:
                if len(files) == 1:
                    raise
                # one bad file does not cost the batch: name it with its reason, go on, exit 2
                reason = str(err) if str(f) in str(err) else f"{f}: {err}"
                refused[str(f)] = reason
                docs[str(f)] = {"error": reason}
                status.line(f"error: {reason}", sys.stderr)
                file_seconds.append(time.perf_counter() - started)
                continue
            # the frames stay arrays until written (segments.dumps): a long recording has a
            # million of them
            doc = res.to_json(frames=False)
            docs[str(f)] = doc
            results.append(res)
            if args.out_dir:
                write_text_atomic(Path(args.out_dir) / f"{f.stem}.json", segments.dumps(doc, end="\n"))
            file_seconds.append(time.perf_counter() - started)
            if progress:
                eta = remaining_s(file_seconds, len(files) - i - 1)
                status.line(f"[{i + 1}/{len(files)}] {f}: {plural(len(res.segments), 'segment')}, "
                            f"{format_duration(file_seconds[-1])}"
                            + (f"  ETA {format_duration(eta)}" if eta else ""), sys.stderr)
                status.show(status_text("segment", i + 1, len(files), eta))
    if args.plot and results:
        from mjx_imitation import plots

        with output_errors(args.plot):
            plots.plot_segmentation(results, args.plot)
    if len(files) == 1:
        obj = docs[str(files[0])]
    elif args.by_file:
        obj = docs
    else:
        obj = [dict(file=str(f), **docs[str(f)]) for f in files]
    if args.json or not args.out_dir:  # as _common.write_json does, with the frames' arrays
        text = segments.dumps(obj, end="\n")
        if args.json and args.json != "-":
            write_text_atomic(args.json, text)
        sys.stdout.write(text)
    if refused:
        print(f"error: {len(refused)} of {plural(len(files), 'file')} refused (named above); "
              f"the other {len(files) - len(refused)} written", file=sys.stderr)
        return 2
    return 0


def _run_live(args, files, limits) -> int:
    """``segment FILE --live``: the recording replayed through the streaming segmenter."""
    import json
    import math

    from mjx_imitation import mocap, segmentation
    from mjx_imitation.segmentation import live

    if not args.live:
        raise UsageError("--latency and --realtime need --live")
    if len(files) != 1:
        raise UsageError(f"--live replays one recording, got {len(files)}")
    for flag, given in (("--out-dir", args.out_dir), ("--plot", args.plot), ("--by-file", args.by_file),
                        ("--gaps split", args.gaps == "split")):
        if given:
            raise UsageError(f"--live does not take {flag}")
    latency = live.LATENCY_S if args.latency is None else args.latency
    check_number("--latency", latency, minimum=0, unit=" s")
    check_outputs_not_inputs([("--json", args.json)], files)
    if args.json:
        check_output_file(args.json, "--json")
    path = files[0]
    if not path.exists():
        raise InputFileError(path, "no such file")
    if path.is_dir():
        raise InputFileError(path, "is a directory, not a recording")
    recording = mocap.read(path, args.format, limits=limits)
    repertoire = segmentation.build_repertoire()
    config = segmentation.SegmentationConfig()
    offline = segmentation.segment_recording(recording, repertoire, config, limits=limits)

    def show(x):
        print(f"{x.time:9.3f} s  {x.label or '(no vote)':<11}  decided at {x.decided_at:.3f} s, "
              f"latency {x.latency_s:.3f} s", flush=True)

    res = live.replay(recording, repertoire, config, latency_s=latency, realtime=args.realtime,
                      on_change=show)
    agree, compared = live.agreement(res, offline, repertoire, config)
    summary = {
        "max_latency_s": res.max_latency_s, "mean_latency_s": res.mean_latency_s,
        "agreement_with_offline": agree, "frames": len(res.labels), "frames_compared": compared,
        "latency_budget_s": latency, "clock": "wall" if args.realtime else "stream+compute",
        "changes": [{"time": x.time, "label": x.label, "module": x.module,
                     "decided_at": x.decided_at, "latency_s": x.latency_s} for x in res.changes],
    }  # fmt: skip
    print(f"live: {len(res.labels)} frames, max latency {res.max_latency_s:.3f} s, mean "
          f"{res.mean_latency_s:.3f} s, agreement with offline {agree:.1%} of {compared} frames",
          flush=True)
    if args.json and args.json != "-":
        def num(v):  # NaN (nothing compared) is null in JSON
            return None if isinstance(v, float) and not math.isfinite(v) else v

        summary = {k: num(v) for k, v in summary.items()}
        write_text_atomic(args.json, json.dumps({"file": str(path), "live": summary}, indent=2) + "\n")
    return 0
