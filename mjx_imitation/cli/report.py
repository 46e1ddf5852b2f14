"""``mjx-imitation report``: the learning figures and report.md of a run directory."""

from __future__ import annotations

from pathlib import Path

from mjx_imitation.cli._common import check_outputs_not_inputs, output_errors

NAME = "report"


def add_parser(subparsers):
    p = subparsers.add_parser(
        NAME,
        help="draw the learning figures (paper Figs. 11-14) and report.md for a run directory",
        description="Read DIR/metrics.json and write the figures (distance, cumulative falls, E_M, "
        "S during learning, mean over runs, one curve per w_S and the baseline) and report.md.",
    )
    p.add_argument("dir", metavar="DIR", help="a train run directory")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from mjx_imitation import report

    if Path(args.dir).is_dir():  # report.md never a file of the run (through a symbolic link)
        check_outputs_not_inputs([("report", Path(args.dir) / report.REPORT_FILE)], [args.dir])
    with output_errors(str(Path(args.dir) / "report.md")):
        path = report.write_report(args.dir)
    print(f"wrote {path}")
    return 0
