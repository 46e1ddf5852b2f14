"""Export one run's learned via-points for a robot (``mjx-imitation export``).

``export(source, out, run=...)`` restores a run directory's checkpoint (``rundir.load_checkpoint``),
picks a run (``rundir.select_run``: ``--run`` selector, default the best final E_M), turns its parameters into the via-point set
exactly as the file will describe it, refuses a motion that breaks a limit
(:mod:`mjx_imitation.export.checks`), maps the angles to servo units
(:mod:`mjx_imitation.servo_map`) and writes JSON or CSV (:mod:`mjx_imitation.export.files`), with
the trial that measured exactly these via-points, their replay over the config's robustness set
(:mod:`mjx_imitation.robustness`) and over a longer horizon. The file formats: ``docs/export_format.md``.
"""

from __future__ import annotations

import datetime
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjx_imitation import __version__, robot, viapoints
from mjx_imitation.errors import ConfigError, MjxImitationError
from mjx_imitation.export.checks import (  # noqa: F401  (re-exported: the export's public API)
    DEFAULT_CHECK_STEP_MS, Violation, format_ms, check_motion, refusal_message,
)
from mjx_imitation.export.viaset import (  # noqa: F401  (re-exported)
    ANGLE_DECIMALS, CLAMP_TOLERANCE_DEG, export_angles_deg, exported_viaset,
)
from mjx_imitation.export.files import (  # noqa: F401
    FORMAT, TRAJECTORY, _csv_text, _json_text, _jsonable, _ms, read_csv,
)
from mjx_imitation.rundir import Checkpoint, load_checkpoint, run_label, select_run, trial_seconds
from mjx_imitation.servo_map import DEFAULT_SERVO_MAP, ServoMap, _plain_number, load_servo_map  # noqa: F401

__all__ = [
    "FORMAT",
    "DEFAULT_SERVO_MAP",
    "ExportRefusedError",
    "ServoMap",
    "load_servo_map",
    "export_angles_deg",
    "export_viaset",
    "exported_viaset",
    "Violation",
    "check_motion",
    "refusal_message",
    "export",
    "read_csv",
    "format_ms",
]


class ExportRefusedError(MjxImitationError, ValueError):
    """The motion breaks a joint range, the servo speed limit or a servo's range.

    Attributes:
      violations: the :class:`Violation` list (worst sample per joint and kind).
    """

    def __init__(self, message: str, violations: Sequence["Violation"] = ()):
        super().__init__(message)
        self.violations = tuple(violations)


# --------------------------------------------------------------------------------------------
# The exported motion
# --------------------------------------------------------------------------------------------



def export_viaset(ckpt: Checkpoint, run: int) -> tuple[viapoints.ViaPointSet, np.ndarray, np.ndarray, Any]:
    """(the set exactly as the export file describes it, degrees [K, J], times ms [K], period ms).

    The set equals what ``viapoint_files.load`` returns for the exported JSON.
    """
    runs = ckpt.runs
    name = f"{Path(ckpt.cfg.motion).stem}-{runs.labels[run]}-seed{int(runs.seed[run])}"
    return exported_viaset(ckpt.layout, ckpt.state["theta"][run], ckpt.joint_ranges_deg, name)


# The longer horizon every export also plays: a walk that learned on short trials may fall later.
HORIZON_MIN_SECONDS = 5.0
HORIZON_MIN_STEPS = 10


def horizon_seconds(ckpt: Checkpoint) -> float:
    """The export's longer horizon (s): at least HORIZON_MIN_STEPS walking steps and
    HORIZON_MIN_SECONDS, and never shorter than the trial."""
    from mjx_imitation import playback

    steps = max(HORIZON_MIN_STEPS, ckpt.cfg.trial.walking_steps)
    return max(HORIZON_MIN_SECONDS, playback.default_seconds(ckpt.layout.base, steps))


def play_horizon(physics, viaset, seconds: float) -> dict:
    """``metadata.horizon``: the walk played for ``seconds`` in MuJoCo C from the standing start:
    {seconds, fell, fall_time_s (None without a fall), distance_m (at the fall or the end)}."""
    from mjx_imitation import engine_mujoco, playback, rollout

    spec = rollout.RolloutSpec.from_seconds(seconds, physics)
    traj = engine_mujoco.play_mujoco(robot.load_model(physics), viaset, spec)
    fell, end = playback.fall_end(traj["fell"])
    return {"seconds": round(spec.seconds, 6), "fell": fell,
            "fall_time_s": round((end + 1) * spec.control_dt, 6) if fell else None,
            "distance_m": round(float(traj["distance"][end]), 6)}


def _format_for(out: Path, fmt: str | None) -> str:
    suffix = out.suffix.lower()
    if fmt is None:
        if suffix not in (".json", ".csv"):
            raise ConfigError(f"--format: not given, and --out {out} ends in neither .json nor .csv")
        fmt = suffix[1:]
    if fmt not in ("json", "csv"):
        raise ConfigError(f"--format: expected json or csv, got {fmt!r}")
    if fmt == "json" and suffix != ".json":
        raise ConfigError(
            f"--out {out}: a JSON export must end in .json (then it is a via-point file that "
            "mjx-imitation play reads)"
        )
    return fmt


def export(
    source,
    out,
    *,
    fmt: str | None = None,
    run: str | None = None,
    servo_map=None,
    check_step_ms: float = DEFAULT_CHECK_STEP_MS,
    allow_saturation: bool = False,
) -> dict:
    """Write the via-points of one run of a checkpoint to ``out`` (formats: module docstring).

    Args:
      source: a run directory, ``DIR/checkpoints`` or ``DIR/checkpoints/<step>``.
      out: the file to write (``.json`` for JSON).
      fmt: "json" or "csv"; None: from ``out``'s suffix.
      run: a ``--run`` selector (None: the best final E_M).
      servo_map: a servo map path or :class:`ServoMap` (None: configs/servo_map.yaml).
      check_step_ms: the sampling step of the limit checks (ms), in (0, 10].
      allow_saturation: export a curve that moves joints faster than the servo's speed limit.
        The simulation that measured the run limits every servo command to that speed, so what
        was measured is the saturated motion, and a servo that saturates the same way plays it;
        the file's ``checks.servo_speed_saturated`` lists where (the violations' descriptions).
        Joint and servo ranges are still refused.

    Returns a summary dict (out, format, run, selected_by, step, update, viapoints, joints,
    period_ms, max_speed_deg_s, speed_limit_deg_s, e_m, saturated_joints).

    Raises:
      ExportRefusedError: the motion breaks a joint range, the servo speed limit (unless
        ``allow_saturation``) or a servo range (nothing is written).
      ConfigError / InputFileError: bad arguments, source or servo map.
    """
    out = Path(out)
    fmt = _format_for(out, fmt)
    step_ms = float(check_step_ms)
    if not (math.isfinite(step_ms) and 0 < step_ms <= 10):
        raise ConfigError(f"--check-step-ms: must be in (0, 10] ms, got {check_step_ms!r}")
    smap = servo_map if isinstance(servo_map, ServoMap) else load_servo_map(servo_map)
    ckpt = load_checkpoint(source)
    index, how = select_run(ckpt, run)
    label = run_label(ckpt.runs, index)
    viaset, deg, times_ms, period_ms = export_viaset(ckpt, index)

    violations, checks = check_motion(viaset, ckpt.joint_ranges_deg, smap, step_ms)
    saturated = [v for v in violations if v.kind == "servo speed"] if allow_saturation else []
    violations = [v for v in violations if v not in saturated]
    if violations:
        raise ExportRefusedError(refusal_message(str(source), label, violations, step_ms), violations)
    if allow_saturation:
        checks["servo_speed_saturated"] = [v.describe() for v in saturated]

    from mjx_imitation import robustness, rundir

    seconds = trial_seconds(ckpt)
    grid = robustness.replay(ckpt.cfg.physics, viaset, seconds, ckpt.cfg.robustness,
                             threads=ckpt.cfg.engine_threads,
                             memory_bytes=int(ckpt.cfg.engine_memory_gb * 1024**3))
    horizon = play_horizon(ckpt.cfg.physics, viaset, horizon_seconds(ckpt))
    units = smap.to_units(deg)
    servo_info = smap.describe()
    metadata = {
        "format": FORMAT,
        "units": {"time": "ms", "angles": "deg", "servo": smap.units},
        "trajectory": TRAJECTORY[viaset.velocity_rule],
        "servo": {**servo_info, "viapoints": [[_plain_number(u) for u in row] for row in units]},
        "checks": checks,
        "provenance": _provenance(ckpt, index, how),
        "trial": {"seconds": seconds, "walking_steps": ckpt.cfg.trial.walking_steps},
        "robustness": grid.to_json(),
        "horizon": horizon,
    }
    if fmt == "json":
        text = _json_text(viaset, deg, times_ms, period_ms, metadata)
    else:
        text = _csv_text(viaset, deg, times_ms, period_ms, units, servo_info, metadata)
    out.parent.mkdir(parents=True, exist_ok=True)
    rundir.write_text_atomic(out, text)  # whole or not at all: no partial <out>.tmp left behind
    speeds = checks["max_speed_deg_s"]
    fastest = max(speeds, key=speeds.get)
    e_m = None if ckpt.metrics is None else _jsonable(float(ckpt.metrics["e_m"][index]))
    return {
        "out": str(out),
        "format": fmt,
        "run": label,
        "run_index": index,
        "selected_by": how,
        "step": ckpt.step,
        "update": ckpt.learn_updates,
        "viapoints": viaset.num_viapoints,
        "joints": viaset.num_joints,
        "period_ms": period_ms,
        "max_speed_deg_s": speeds[fastest],
        "max_speed_joint": fastest,
        "speed_limit_deg_s": checks["servo_speed_limit_deg_s"],
        "e_m": e_m,
        "distance_m": None if ckpt.metrics is None else _jsonable(float(ckpt.metrics["distance"][index])),
        "fell": None if ckpt.metrics is None else bool(ckpt.metrics["fell"][index] > 0.5),
        "metrics_source": ckpt.metrics_source,
        "trial_seconds": seconds,
        "horizon": horizon,
        "robustness_fall_fraction": grid.fall_fraction,
        "robustness_points": int(grid.fell.size),
        "robustness_summary": grid.summary(),
        "saturated_joints": [v.joint for v in saturated],
    }


def _provenance(ckpt: Checkpoint, run: int, how: str) -> dict:
    runs = ckpt.runs
    metrics = None
    if ckpt.metrics is not None:
        metrics = {
            "source": ckpt.metrics_source,
            "update": ckpt.learn_updates,
            "note": "the trial of exactly the exported via-points (learning update `update`; "
            "the final trial when update = num_updates)",
            **{f: _jsonable(round(float(v[run]), 6)) for f, v in ckpt.metrics.items()},
        }
    return {
        "exported_by": f"mjx_imitation {__version__}",
        "exported_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "source": str(ckpt.run_dir.resolve()),
        "checkpoint": str(ckpt.checkpoint_dir.resolve()),
        "checkpoint_step": ckpt.step,
        "update": ckpt.learn_updates,
        "num_updates": ckpt.cfg.learning.num_updates,
        "baseline_fit_updates": ckpt.fit_updates,
        "run": {
            "label": run_label(runs, run),
            "index": run,
            "group": runs.labels[run],
            "w_s": round(float(runs.w_s[run]), 6),  # float32 in Runs
            "w_d": round(float(runs.w_d[run]), 6),
            "seed": int(runs.seed[run]),
            "baseline": bool(runs.baseline[run]),
            "control": bool(runs.control[run]),
        },
        "selected_by": how,
        "training_seed": ckpt.cfg.seed,
        "motion": ckpt.cfg.motion,
        "learned_parameters": ckpt.layout.size,
        "metrics": metrics,
        "config_file": str((ckpt.run_dir / "config.yaml").resolve()),
        "config": ckpt.cfg.to_dict(),
    }
