"""``mjx-imitation export``: a learned walk's via-points for a robot (JSON or CSV)."""

from __future__ import annotations

from mjx_imitation.cli._common import check_output_file, check_outputs_not_inputs, output_errors
from mjx_imitation.errors import ConfigError

NAME = "export"


def add_parser(subparsers):
    from mjx_imitation import export  # the default check step shown in --help

    step = export.DEFAULT_CHECK_STEP_MS
    p = subparsers.add_parser(
        NAME,
        help="write a learned walk's via-points for a robot (JSON or CSV; ms, degrees, servo units)",
        description="Write the learned via-points of one run of a training checkpoint: every "
        "joint's angle in degrees at each via-point time in milliseconds, the velocity rule, "
        "loop and period, the angles in the robot's servo units (a servo map) and provenance "
        "(config, update, seed, w_S, metrics, source, version, date). JSON is a via-point file "
        "that `mjx-imitation play FILE` plays; CSV is a '#' comment header with the same "
        "information, then time_ms, one column per joint (deg) and servo<id> columns (units). "
        "The motion is refused (exit code 2, nothing written) when its trajectory, checked every "
        "1 ms over a cycle including the loop seam, leaves a joint range or a servo's min/max or "
        "moves faster than the servo speed limit (60 deg per 0.14 s); the error says which joint, "
        "when (ms), the value and the limit.",
    )
    p.add_argument("source", metavar="DIR|CHECKPOINT",
                   help="a train run directory (its latest checkpoint) or DIR/checkpoints/<step>")
    p.add_argument("--run", action="append", metavar="SELECTOR",
                   help="the run: w_S=<weight> or baseline, and seed=<n>, e.g. w_S=0.6,seed=0 or "
                   "baseline,seed=1 (or index=<i>); without seed the group's best (below); "
                   "default: the best run: the highest E_M over the robustness set when the final "
                   "walks were replayed, else the highest final E_M")
    p.add_argument("--format", choices=("json", "csv"),
                   help="json (a via-point file) or csv; default: from --out's suffix")
    p.add_argument("--out", required=True, metavar="FILE", help="the file to write (.json for JSON)")
    p.add_argument("--servo-map", metavar="YAML",
                   help="servo map (per joint: id, direction, zero offset, units/deg, centre, "
                   "min/max); default configs/servo_map.yaml, the project's robot model")
    p.add_argument("--allow-servo-saturation", action="store_true",
                   help="export a walk whose curve moves a joint faster than the servo speed limit "
                   "(refused otherwise): the simulation that measured it limited every servo "
                   "command to that speed, so the measured motion is the saturated one; the "
                   "file's checks list where (servo_speed_saturated). Ranges are still refused")
    p.add_argument("--check-step-ms", type=float, default=step, metavar="MS",
                   help="sampling step of the joint-range, speed and servo-range checks "
                   f"(default {step:g} ms)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Writes the file and prints one summary line."""
    from mjx_imitation import export

    runs = args.run or []
    if len(runs) > 1:
        raise ConfigError(f"--run: an export holds one run; got {len(runs)} ({', '.join(runs)})")
    from mjx_imitation import package_data

    servo_map = args.servo_map if args.servo_map is not None else package_data.servo_map()
    check_outputs_not_inputs([("--out", args.out)], [args.source, servo_map])
    check_output_file(args.out, "--out")  # the suffix is export's to check (it follows --format)
    with output_errors(args.out):  # written whole or not at all (export writes a .tmp, then renames)
        summary = export.export(
            args.source,
            args.out,
            fmt=args.format,
            run=runs[0] if runs else None,
            servo_map=args.servo_map,
            check_step_ms=args.check_step_ms,
            allow_saturation=args.allow_servo_saturation,
        )
    ms = export.format_ms
    period = f", cycle {ms(summary['period_ms'])} ms" if summary["period_ms"] is not None else ""
    print(
        f"wrote {summary['out']} ({summary['format']}): run {summary['run']} "
        f"({summary['selected_by']}), checkpoint step {summary['step']} (learning update "
        f"{summary['update']}); {summary['viapoints']} via-points x {summary['joints']} joints{period}; "
        f"fastest joint {summary['max_speed_joint']} {summary['max_speed_deg_s']:.0f} deg/s "
        f"(servo limit {summary['speed_limit_deg_s']:.0f} deg/s)"
    )
    if summary["saturated_joints"]:
        print(f"servo saturation allowed: {', '.join(summary['saturated_joints'])} exceed the "
              "speed limit (as measured: the simulation played them speed-limited)")
    trial = summary["trial_seconds"]
    if summary["distance_m"] is not None:
        fell = "fell" if summary["fell"] else "no fall"
        print(f"measured ({summary['metrics_source']}, a trial of {trial:g} s): D {summary['distance_m']:.4f} m, "
              f"{fell}, E_M {summary['e_m']:.4f} m")
    else:
        print("measured: these via-points have not been played by the run yet (not its final checkpoint)")
    print(f"robustness set over the {trial:g} s trial: {summary['robustness_summary']} (friction x servo "
          "gain x mass x control delay, each with start noise; MuJoCo C)")
    h = summary["horizon"]
    if h["fell"]:
        beyond = (f", beyond the {trial:g} s it learned on" if h["fall_time_s"] > trial
                  else f", within the {trial:g} s it learned on")
        print(f"horizon {h['seconds']:g} s: falls at {h['fall_time_s']:g} s{beyond} (D {h['distance_m']:.3f} m "
              "before the fall; MuJoCo C)")
    else:
        print(f"horizon {h['seconds']:g} s: no fall, D {h['distance_m']:.3f} m (MuJoCo C)")
    return 0
