"""``mjx-imitation segment``: label recordings of people with the robot's repertoire motions."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from mjx_imitation.cli._common import plural, write_json
from mjx_imitation.errors import InputFileError, UsageError

NAME = "segment"
FORMATS = ("auto", "utkinect", "msr3d", "msrc12", "ntu", "bvh", "native")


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
        "for each input (then stdout only when --json is given).",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="recording(s)")
    p.add_argument("--format", default="auto", choices=FORMATS,
                   help="file format (default: detected from the content)")
    p.add_argument("--json", metavar="OUT", help="also write the JSON to this file")
    p.add_argument("--out-dir", metavar="DIR", help="write DIR/<file stem>.json for each input")
    p.add_argument("--by-file", action="store_true",
                   help="several files: one JSON object keyed by file instead of a list")
    p.add_argument("--plot", metavar="PNG",
                   help="draw labels, similarity of every module, period and phase over time")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from mjx_imitation import mocap, segmentation

    files = [Path(f) for f in args.files]
    for f in files:
        if not f.exists():
            raise InputFileError(f, "no such file")
        if f.is_dir():
            raise InputFileError(f, "is a directory, not a recording")
    if args.out_dir and len({f.stem for f in files}) < len(files):
        raise UsageError("--out-dir needs input files with distinct stems")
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
            print(f"[{i + 1}/{len(files)}] {f}: {plural(len(res.segments), 'segment')}", file=sys.stderr)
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
        write_json(obj, args.json)
    return 0
