"""``mjx-imitation evaluate``: what the report shows of a finished run beyond its learning."""

from __future__ import annotations

from pathlib import Path

from mjx_imitation.cli._common import output_errors

NAME = "evaluate"


def add_parser(subparsers):
    p = subparsers.add_parser(
        NAME,
        help="replay a finished run's final walks over the robustness set and bound the reachable S_m, "
        "for its report",
        description="Compute what `report` shows of a finished run beyond its learning, and store it in "
        "DIR/evaluation.json: every run's final walk replayed over the config's robustness set (unless "
        "training stored it already) and, with the conventional baseline, the highest posture S_m the "
        "robot's body can reach against the demonstration. `report` only reads it.",
    )
    p.add_argument("dir", metavar="DIR", help="a finished train run directory")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from mjx_imitation.rundir import evaluation as run_evaluation

    with output_errors(str(Path(args.dir) / "evaluation.json")):
        run_evaluation.evaluate(args.dir)
    print(f"wrote {Path(args.dir) / 'evaluation.json'}; `mjx-imitation report {args.dir}` shows it")
    return 0
