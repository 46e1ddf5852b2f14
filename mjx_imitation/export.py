"""Export a learned walk for a real robot: ``mjx-imitation export DIR|CHECKPOINT``.

What is written: the via-points of ONE run of a training launch (``train.py``'s run directory),
as the learned parameters of one checkpoint make them: every joint of the model (its J = 17 joints
in :data:`mjx_imitation.robot.JOINT_NAMES` order), times in MILLISECONDS, angles in DEGREES, the
velocity rule (with it the trajectory between via-points is fixed: viapoints.py, Eqs. 5-7), loop
and period, the same angles in the robot's own servo units (a servo map, below), and provenance.

Which checkpoint and run
------------------------
``SOURCE`` is a run directory (its latest checkpoint), ``DIR/checkpoints`` (the same) or one
checkpoint ``DIR/checkpoints/<step>``. The run is the one with the best final E_M (the E_M of the
last learning update recorded for the checkpoint's step, from DIR/metrics.json; ties: the first
run) unless ``--run`` names one: comma-separated ``w_S=<weight>`` or ``baseline``, and
``seed=<n>`` (the run's index within its group, as in metrics.json), e.g. ``w_S=0.6,seed=0`` or
``baseline,seed=1``; ``index=<i>`` names a run by its index in metrics.json's ``runs``. A selector
that matches several runs (``w_S=0.6`` without a seed) takes the best final E_M among them; one
that matches none is an error that lists the runs.

Note on the metrics: a learning update evaluates the via-points it starts from, then steps them,
so the metrics recorded for update u describe the via-points before u's step; the exported
via-points are those after it (what the checkpoint holds). ``provenance.metrics`` says so.

JSON format (``--format json``, file suffix ``.json``)
------------------------------------------------------
A standard via-point file (:mod:`mjx_imitation.viapoints`), loadable by ``viapoints.load``,
``playback.load_motion`` and ``mjx-imitation play FILE``, using the format's optional
``time_unit: ms`` and ``metadata`` keys::

    {
      "name": "walk-w_S=0.6-seed0",
      "time_unit": "ms",                 # every time and the period in milliseconds
      "loop": true,
      "period": 1000.0,                  # ms (only for loop: true)
      "velocity_rule": "neighbours",
      "steps_per_cycle": 2,
      "joints": ["head_yaw", ..., "right_ankle_roll"],        # all 17, JOINT_NAMES order
      "viapoints": [
        {"time": 0.0, "angles": [0.0, ..., -0.0]},            # degrees, one per joint
        ...
      ],
      "metadata": {
        "format": "mjx_imitation.export/1",
        "units": {"time": "ms", "angles": "deg", "servo": "..."},
        "trajectory": "how the joints move between via-points (the velocity rule)",
        "servo": {"map": PATH, "robot": ..., "units": ..., "formula": ..., "integer_units": true,
                  "joints": {name: {id, direction, zero_offset_deg, units_per_deg, center, min, max}},
                  "ids": [servo id per joint],
                  "viapoints": [[servo units per joint] per via-point]},
        "checks": {"sample_step_ms": 1.0, "samples": ..., "checked_from_ms": 0.0,
                   "checked_to_ms": 1000.0, "joint_ranges_deg": {...},
                   "servo_speed_limit_deg_s": 428.571..., "max_speed_deg_s": {joint: ...},
                   "angle_extremes_deg": {joint: [min, max]}, "servo_extremes": {joint: [min, max]}},
        "provenance": {"exported_by", "exported_at" (UTC), "source", "checkpoint",
                       "checkpoint_step", "update", "num_updates", "baseline_fit_updates",
                       "run": {label, index, group, w_s, seed, baseline}, "selected_by",
                       "training_seed", "motion", "learned_parameters", "metrics", "config_file",
                       "config"}
      }
    }

Angles are the learned values rounded to 1e-6 deg (float32 training parameters hold about 1e-5
deg), written as shortest round-trip decimals; times are the motion's own times in ms, as the
shortest decimal (at most 9 decimals) for which ``time / 1000`` gives back the seconds exactly, or
to within one unit in the last place where none does (0.333333 s -> 333.333 ms). A learned angle
that float32 rounding puts at most 1e-5 deg outside its joint range (a parameter clipped at its
bound) is set to the bound.

CSV format (``--format csv``)
-----------------------------
A block of ``#`` comment lines, then a header row and one row per via-point::

    # mjx_imitation via-point export (format mjx_imitation.export/1)
    # (a few lines describing the columns)
    # name: "walk-w_S=0.6-seed0"          <- "# key: value" lines, each value one JSON value
    # time_unit: "ms"
    # angle_unit: "deg"
    # loop: true
    # period_ms: 1000.0                    (null when the motion does not loop)
    # velocity_rule: "neighbours"
    # trajectory: "..."
    # steps_per_cycle: 2
    # joints: [...]
    # servo: {... as in JSON, without the per-via-point rows}
    # checks: {...}
    # provenance: {...}
    time_ms,head_yaw,...,right_ankle_roll,servo0,...,servo16
    0.0,0.0,...,7500,...

``time_ms``: the via-point's time (ms); then one column per joint named by the joint: its angle
(degrees); then ``servo<id>``: the same angle in servo units for the servo with that id (the
servo map's ``joints`` and ``ids`` in the ``servo`` line say which joint each id drives), in the
joints' order. :func:`read_csv` reads it back; any CSV reader that skips ``#`` lines reads the
table (``pandas.read_csv(f, comment="#")``).

Servo map
---------
``configs/servo_map.yaml`` (default; ``--servo-map`` for another) gives per joint the servo id,
direction (+-1), zero offset (deg), units per degree, centre and min/max (servo units)::

    units = center + units_per_deg * (direction * angle_deg + zero_offset_deg)

rounded to the nearest integer when ``integer_units`` (default true). The file documents its
defaults for the project's robot model (ids 0-16 in JOINT_NAMES order, 3500..11500 over 270
degrees, 7500 centre, 29.63 units/deg, directions from the MJCF axes).

Refusals
--------
The exporter samples the trajectory the file describes (``viapoints.sample``, float64) every
``--check-step-ms`` (1 ms) over one cycle, the via-point times and, for a loop, the seam back to
via-point 0 included, and refuses (no file written, :class:`ExportRefusedError`, exit code 2)
when any joint leaves its joint range (the model's), moves faster than the servo speed limit
(:data:`mjx_imitation.robot.SERVO_MAX_SPEED_RAD_S`, 60 deg per 0.14 s) or is sent outside its
servo's [min, max]. The message names, for each offending joint, the worst sample (time in ms,
value, the limit) and how many samples break it between which times, e.g.::

    run.dir: export refused: run w_S=0.6,seed=0 breaks the servo speed limit:
    left_knee_pitch at 240 ms: 512.3 deg/s, over the servo speed limit 428.6 deg/s
    (17 samples from 232 to 248 ms) (trajectory checked every 1 ms)

(one line).
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import difflib
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

from mjx_imitation import __version__, package_data, robot, viapoints
from mjx_imitation.errors import ConfigError, InputFileError, MjxImitationError

__all__ = [
    "FORMAT",
    "DEFAULT_SERVO_MAP",
    "ExportRefusedError",
    "ServoMap",
    "load_servo_map",
    "Checkpoint",
    "load_checkpoint",
    "run_label",
    "select_run",
    "export_angles_deg",
    "export_viaset",
    "Violation",
    "check_motion",
    "refusal_message",
    "export",
    "read_csv",
]

FORMAT = "mjx_imitation.export/1"
DEFAULT_SERVO_MAP = package_data.servo_map()  # mjx_imitation/configs/servo_map.yaml

ANGLE_DECIMALS = 6  # exported degrees are rounded to 1e-6 deg
CLAMP_TOLERANCE_DEG = 1e-5  # float32 rounding of a parameter clipped at its bound
LIMIT_TOLERANCE_DEG = 1e-9  # trajectory checks (float64): beyond the range by more is refused
SPEED_TOLERANCE_DEG_S = 1e-6
DEFAULT_CHECK_STEP_MS = 1.0
MAX_LISTED_VIOLATIONS = 8

TRAJECTORY = {
    "neighbours": (
        "between two adjacent via-points each joint follows the cubic with the via-points' angles "
        "and angular velocities at both ends (paper Eqs. 5-7); the velocity at a via-point is the "
        "slope there of the parabola through it and its two neighbours, "
        "v_k = (h_k d_(k-1) + h_(k-1) d_k) / (h_(k-1) + h_k), h_k = t_(k+1) - t_k, "
        "d_k = (a_(k+1) - a_k) / h_k; with loop the neighbours wrap around (via-point 0 follows "
        "the last one at the period); without loop the first and last via-points have zero velocity"
    ),
    "zero": (
        "between two adjacent via-points each joint follows the cubic with the via-points' angles "
        "and zero angular velocity at both ends (paper Eqs. 5-7): every via-point is a momentary rest"
    ),
}


class ExportRefusedError(MjxImitationError, ValueError):
    """The motion breaks a joint range, the servo speed limit or a servo's range.

    Attributes:
      violations: the :class:`Violation` list (worst sample per joint and kind).
    """

    def __init__(self, message: str, violations: Sequence["Violation"] = ()):
        super().__init__(message)
        self.violations = tuple(violations)


# --------------------------------------------------------------------------------------------
# Servo map
# --------------------------------------------------------------------------------------------

_MAP_KEYS = ("robot", "units", "integer_units", "defaults", "joints")
_JOINT_FIELDS = ("id", "direction", "zero_offset_deg", "units_per_deg", "center", "min", "max")


@dataclasses.dataclass(frozen=True, eq=False)
class ServoMap:
    """Joint angles (degrees) -> servo units, per joint of :data:`robot.JOINT_NAMES` (arrays [J]).

    ``units = center + units_per_deg * (direction * angle_deg + zero_offset_deg)``, rounded to
    the nearest integer when ``integer_units``.
    """

    path: str
    robot: str
    units: str
    integer_units: bool
    joints: tuple
    ids: np.ndarray
    direction: np.ndarray
    zero_offset_deg: np.ndarray
    units_per_deg: np.ndarray
    center: np.ndarray
    min: np.ndarray
    max: np.ndarray

    def to_units(self, angles_deg) -> np.ndarray:
        """Servo units ``[..., J]`` of joint angles ``[..., J]`` (degrees), float64."""
        a = np.asarray(angles_deg, dtype=np.float64)
        u = self.center + self.units_per_deg * (self.direction * a + self.zero_offset_deg)
        return np.rint(u) if self.integer_units else u

    def joint_entries(self) -> dict:
        return {
            n: {
                "id": int(self.ids[j]),
                "direction": int(self.direction[j]),
                "zero_offset_deg": float(self.zero_offset_deg[j]),
                "units_per_deg": float(self.units_per_deg[j]),
                "center": _plain_number(self.center[j]),
                "min": _plain_number(self.min[j]),
                "max": _plain_number(self.max[j]),
            }
            for j, n in enumerate(self.joints)
        }

    def describe(self) -> dict:
        """The map as exported (JSON-ready)."""
        return {
            "map": self.path,
            "robot": self.robot,
            "units": self.units,
            "formula": "units = center + units_per_deg * (direction * angle_deg + zero_offset_deg)"
            + (", rounded to the nearest integer" if self.integer_units else ""),
            "integer_units": self.integer_units,
            "joints": self.joint_entries(),
            "ids": [int(i) for i in self.ids],
        }


def _plain_number(x):
    x = float(x)
    return int(x) if x.is_integer() and abs(x) < 2**53 else x


def load_servo_map(path=None) -> ServoMap:
    """Read and validate a servo map (YAML or JSON; format: ``configs/servo_map.yaml``).

    Every joint of :data:`robot.JOINT_NAMES` must be listed, and no other; unknown keys, missing
    fields, wrong types, ``direction`` other than +-1, ``units_per_deg <= 0``, ``min >= max`` and
    duplicate ids raise :class:`InputFileError` naming the entry.
    """
    path = Path(path) if path is not None else DEFAULT_SERVO_MAP
    data = viapoints._read(path)
    if not isinstance(data, Mapping):
        raise InputFileError(
            path, f"expected a mapping with 'joints' at the top level, got {viapoints._type_name(data)}"
        )
    viapoints._check_keys(path, None, data, _MAP_KEYS)
    for key in ("robot", "units"):
        if key in data and not isinstance(data[key], str):
            raise InputFileError(path, f"expected a string, got {viapoints._type_name(data[key])}", key)
    integer = data.get("integer_units", True)
    if not isinstance(integer, bool):
        raise InputFileError(
            path, f"expected true or false, got {viapoints._type_name(integer)}", "integer_units"
        )
    defaults = data.get("defaults", {})
    if not isinstance(defaults, Mapping):
        raise InputFileError(path, f"expected a mapping, got {viapoints._type_name(defaults)}", "defaults")
    viapoints._check_keys(path, "defaults", defaults, _JOINT_FIELDS[1:])
    if "joints" not in data:
        raise InputFileError(path, "missing field 'joints'")
    joints = data["joints"]
    if not isinstance(joints, Mapping):
        raise InputFileError(
            path, f"expected a mapping joint name -> servo, got {viapoints._type_name(joints)}", "joints"
        )
    for name in joints:
        if name not in robot.JOINT_NAMES:
            near = difflib.get_close_matches(str(name), robot.JOINT_NAMES, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise InputFileError(path, f"unknown joint {name!r}{hint}", "joints")
    missing = [n for n in robot.JOINT_NAMES if n not in joints]
    if missing:
        raise InputFileError(
            path, f"missing joints {', '.join(missing)} (every joint of the model needs a servo)",
            "joints",
        )

    values: dict[str, list] = {f: [] for f in _JOINT_FIELDS}
    seen_ids: dict[int, str] = {}
    for name in robot.JOINT_NAMES:
        entry = joints[name]
        where = f"joints.{name}"
        if not isinstance(entry, Mapping):
            raise InputFileError(path, f"expected a mapping, got {viapoints._type_name(entry)}", where)
        viapoints._check_keys(path, where, entry, _JOINT_FIELDS)
        merged = {**defaults, **entry}
        for f in _JOINT_FIELDS:
            if f not in merged:
                raise InputFileError(path, f"missing field {f!r} (not in defaults either)", where)
        sid = merged["id"]
        if isinstance(sid, bool) or not isinstance(sid, int) or sid < 0:
            shown = repr(sid) if isinstance(sid, (int, float, str)) else viapoints._type_name(sid)
            raise InputFileError(path, f"expected an integer >= 0, got {shown}", f"{where}.id")
        if sid in seen_ids:
            raise InputFileError(path, f"servo id {sid} is also the id of {seen_ids[sid]}", f"{where}.id")
        seen_ids[sid] = name
        direction = merged["direction"]
        if isinstance(direction, bool) or direction not in (1, -1):
            shown = (repr(direction) if isinstance(direction, (int, float, str))
                     else viapoints._type_name(direction))
            raise InputFileError(path, f"expected 1 or -1, got {shown}", f"{where}.direction")
        nums = {
            f: viapoints._number(path, f"{where}.{f}", merged[f])
            for f in ("zero_offset_deg", "units_per_deg", "center", "min", "max")
        }
        if not nums["units_per_deg"] > 0:
            raise InputFileError(
                path, f"must be > 0, got {viapoints._num(nums['units_per_deg'])}", f"{where}.units_per_deg"
            )
        if not nums["min"] < nums["max"]:
            raise InputFileError(
                path,
                f"min {viapoints._num(nums['min'])} must be below max {viapoints._num(nums['max'])}",
                where,
            )
        values["id"].append(sid)
        values["direction"].append(int(direction))
        for f, v in nums.items():
            values[f].append(v)
    return ServoMap(
        path=str(path),
        robot=str(data.get("robot", "")),
        units=str(data.get("units", "servo units")),
        integer_units=integer,
        joints=tuple(robot.JOINT_NAMES),
        ids=np.asarray(values["id"], dtype=np.int64),
        direction=np.asarray(values["direction"], dtype=np.float64),
        **{f: np.asarray(values[f], dtype=np.float64)
           for f in ("zero_offset_deg", "units_per_deg", "center", "min", "max")},
    )


# --------------------------------------------------------------------------------------------
# Checkpoints and runs
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class Checkpoint:
    """One restored checkpoint of a training run directory.

    Attributes:
      run_dir, checkpoint_dir: the run directory and ``run_dir/checkpoints/<step>``.
      step: the checkpoint's step (baseline fit updates + learning updates done).
      cfg, layout, runs: the run's TrainConfig, sweep.ParameterLayout and sweep.Runs.
      state: the restored state tree (``state["theta"][run]``: learned parameters, rad).
      fit_updates, learn_updates: updates of each phase done at ``step``.
      metrics: field -> [R] values of the last learning update done (None before the first),
        from metrics.json when it holds that update, else from the checkpoint itself.
      metrics_source: "metrics.json", "checkpoint" or None.
      joint_ranges_deg: the model's joint ranges (degrees), by joint name.
    """

    run_dir: Path
    checkpoint_dir: Path
    step: int
    cfg: Any
    layout: Any
    runs: Any
    state: dict
    fit_updates: int
    learn_updates: int
    metrics: dict | None
    metrics_source: str | None
    joint_ranges_deg: dict


def _resolve_source(path: Path) -> tuple[Path, int | None]:
    if path.parent.name == "checkpoints" and path.name.isdigit() and (
        path.parent.parent / "config.yaml"
    ).is_file():
        return path.parent.parent, int(path.name)  # load_checkpoint says if the step is missing
    if not path.exists():
        raise InputFileError(path, "no such run directory or checkpoint")
    if (path / "config.yaml").is_file():
        return path, None
    if path.name == "checkpoints" and (path.parent / "config.yaml").is_file():
        return path.parent, None
    if path.parent.name == "checkpoints" and (path.parent.parent / "config.yaml").is_file():
        if not path.name.isdigit():
            raise InputFileError(path, "not a checkpoint (expected DIR/checkpoints/<step>)")
        return path.parent.parent, int(path.name)
    raise InputFileError(
        path, "not a training run directory (no config.yaml) nor one of its checkpoints "
        "(DIR/checkpoints/<step>)"
    )


def load_checkpoint(source) -> Checkpoint:
    """Restore a run directory's latest checkpoint, or the checkpoint ``DIR/checkpoints/<step>``."""
    from mjx_imitation import rundir

    source = Path(source)
    run_dir, step = _resolve_source(source)
    rd = rundir.RunDir(run_dir)
    if not rd.checkpoint_dir.is_dir():
        raise ConfigError(f"{run_dir}: no checkpoint yet")
    with rd.checkpointer() as manager:
        steps = manager.all_steps()
    if step is not None and step not in steps:
        raise InputFileError(
            source, f"no such checkpoint (the run's checkpoints: {', '.join(map(str, steps)) or 'none'})"
        )
    run = rundir.restore(run_dir, step)
    setup, tree = run.setup, run.state
    F = setup.fit_updates
    fit_done, learn_done = min(run.step, F), max(0, run.step - F)
    metrics, msource = checkpoint_metrics(rd, setup, tree, run.step)
    return Checkpoint(
        run_dir=run_dir,
        checkpoint_dir=rd.checkpoint_dir / str(run.step),
        step=run.step,
        cfg=setup.cfg,
        layout=setup.layout,
        runs=setup.runs,
        state=tree,
        fit_updates=fit_done,
        learn_updates=learn_done,
        metrics=metrics,
        metrics_source=msource,
        joint_ranges_deg=robot.joint_ranges_deg(setup.model),
    )


def checkpoint_metrics(rd, setup, tree, step: int):
    """The trial of the via-points this checkpoint holds: ({trial field: [R]}, source) or
    (None, None) when they have not been played yet.

    Learning update u's via-points (checkpoint F + u) are measured by update u + 1 (metrics.json
    ``per_run[f][r][u]``), and the last ones by the final trial (``final``); see rundir.py.
    """
    from mjx_imitation import rundir

    u = setup.learning_update(step)
    U = setup.cfg.learning.num_updates
    if u < 0:
        return None, None  # inside the baseline's fit
    fields = rundir.trial_fields()
    doc = rd.read_metrics() if rd.metrics_path.is_file() else None
    if u == U:
        if doc is not None and doc["final"] is not None:
            return {f: _nan_array(doc["final"]["per_run"][f]) for f in fields}, "metrics.json final"
        if int(tree["final_done"]):
            return {f: np.asarray(tree["final"][f], np.float64) for f in fields}, "checkpoint final"
        return None, None
    if doc is not None and doc["completed_updates"] > u:
        return {f: _nan_array([row[u] for row in doc["per_run"][f]]) for f in fields}, "metrics.json"
    return None, None


def _nan_array(values) -> np.ndarray:
    return np.array([np.nan if v is None else float(v) for v in values], np.float64)


def run_label(runs, i: int) -> str:
    """``w_S=0.6,seed=0`` / ``baseline,seed=1`` / ``control,w_S=0.6,seed=0``: how --run names run ``i``."""
    if runs.control[i]:
        return f"control,{runs.labels[i].split(' ', 1)[1]},seed={int(runs.seed[i])}"
    return f"{runs.labels[i]},seed={int(runs.seed[i])}"


def _selector_error(text: str, item: str) -> ConfigError:
    return ConfigError(
        f"--run {text}: cannot read {item!r} (expected w_S=<weight> or baseline, optionally control, "
        "and seed=<n>, e.g. w_S=0.6,seed=0, baseline,seed=1 or control,w_S=0.6,seed=0; or index=<i>)"
    )


def _parse_selector(text: str) -> dict:
    sel: dict[str, Any] = {}
    items = [s.strip() for s in str(text).split(",")]
    if not any(items):
        raise _selector_error(text, text)
    for item in items:
        key, _, value = item.partition("=")
        key = key.strip().lower()
        value = value.strip()
        if item.lower() == "control":
            sel["control"] = True
        elif item.lower() == "baseline":
            if "w_s" in sel:
                raise ConfigError(f"--run {text}: give w_S=<weight> or baseline, not both")
            sel["baseline"] = True
        elif key in ("w_s", "ws") and value:
            if sel.get("baseline"):
                raise ConfigError(f"--run {text}: give w_S=<weight> or baseline, not both")
            try:
                sel["w_s"] = float(value)
            except ValueError:
                raise _selector_error(text, item) from None
        elif key in ("seed", "index") and value:
            try:
                sel[key] = int(value)
            except ValueError:
                raise _selector_error(text, item) from None
        else:
            raise _selector_error(text, item)
    return sel


def select_run(ckpt: Checkpoint, selector: str | None = None) -> tuple[int, str]:
    """(run index, how it was chosen) for ``--run selector`` (None: the best final E_M)."""
    runs = ckpt.runs
    candidates = list(range(runs.count))
    if selector is not None:
        sel = _parse_selector(selector)
        cand = []
        for i in candidates:
            if "index" in sel and i != sel["index"]:
                continue
            if sel.get("baseline") and not runs.baseline[i]:
                continue
            if bool(sel.get("control")) != bool(runs.control[i]) and "index" not in sel:
                continue
            weight = runs.control_w_s[i] if runs.control[i] else runs.w_s[i]
            if "w_s" in sel and (runs.baseline[i] or abs(float(weight) - sel["w_s"]) > 1e-6):
                continue
            if "seed" in sel and int(runs.seed[i]) != sel["seed"]:
                continue
            cand.append(i)
        if not cand:
            listed = ", ".join(f"{run_label(runs, i)} (index={i})" for i in range(runs.count))
            raise ConfigError(f"--run {selector}: no such run in {ckpt.run_dir}; its runs: {listed}")
        candidates = cand
    if len(candidates) == 1:
        return candidates[0], ("the only run" if selector is None else f"--run {selector}")
    if ckpt.metrics is None:
        raise ConfigError(
            f"{ckpt.checkpoint_dir}: the via-points of this checkpoint have not been played yet, so "
            f"there is no E_M to choose a run by; name one with --run "
            f"(e.g. --run {run_label(runs, candidates[0])})"
        )
    e_m = np.asarray(ckpt.metrics["e_m"], np.float64)[candidates]
    e_m = np.where(np.isfinite(e_m), e_m, -np.inf)
    best = candidates[int(np.argmax(e_m))]
    value = float(ckpt.metrics["e_m"][best])
    what = "all runs" if selector is None else f"the runs matching --run {selector}"
    return best, f"best final E_M ({value:.6g} m at update {ckpt.learn_updates}) of {what}"


# --------------------------------------------------------------------------------------------
# The exported motion
# --------------------------------------------------------------------------------------------


def _ms(t_seconds: float) -> float:
    """Milliseconds as a short decimal: the shortest one (at most 9 decimals) whose value / 1000
    is ``t_seconds`` exactly, else ``t_seconds * 1000`` rounded to 9 decimals (1 ulp away)."""
    t = float(t_seconds)
    for digits in range(10):
        c = round(t * 1000.0, digits) + 0.0
        if c / 1000.0 == t:
            return c
    return round(t * 1000.0, 9) + 0.0


def export_angles_deg(angles_rad, joint_ranges_deg: Mapping[str, tuple]) -> np.ndarray:
    """Degrees ``[K, J]`` as exported: rounded to 1e-6 deg; values at most CLAMP_TOLERANCE_DEG
    outside their joint range (float32 rounding of a clipped parameter) set to the bound."""
    deg = np.round(np.rad2deg(np.asarray(angles_rad, np.float64)), ANGLE_DECIMALS) + 0.0
    lo = np.array([joint_ranges_deg[n][0] for n in robot.JOINT_NAMES])
    hi = np.array([joint_ranges_deg[n][1] for n in robot.JOINT_NAMES])
    deg = np.where((deg < lo) & (deg >= lo - CLAMP_TOLERANCE_DEG), lo, deg)
    deg = np.where((deg > hi) & (deg <= hi + CLAMP_TOLERANCE_DEG), hi, deg)
    return deg


def export_viaset(ckpt: Checkpoint, run: int) -> tuple[viapoints.ViaPointSet, np.ndarray, np.ndarray, Any]:
    """(the set exactly as the export file describes it, degrees [K, J], times ms [K], period ms).

    The set equals what ``viapoints.load`` returns for the exported JSON.
    """
    layout = ckpt.layout
    base = layout.base
    deg = export_angles_deg(layout.angles_of(ckpt.state["theta"][run]), ckpt.joint_ranges_deg)
    times_ms = np.array([_ms(t) for t in np.asarray(base.times, np.float64)])
    period_ms = _ms(float(base.period)) if base.loop else None
    runs = ckpt.runs
    name = f"{Path(ckpt.cfg.motion).stem}-{runs.labels[run]}-seed{int(runs.seed[run])}"
    viaset = viapoints.ViaPointSet(
        times=times_ms / 1000.0,
        angles=np.deg2rad(deg),
        period=None if period_ms is None else period_ms / 1000.0,
        loop=bool(base.loop),
        velocity_rule=base.velocity_rule,
        name=name,
        steps_per_cycle=base.steps_per_cycle,
    )
    return viaset, deg, times_ms, period_ms


# --------------------------------------------------------------------------------------------
# Checks
# --------------------------------------------------------------------------------------------


def _fmt_ms(t_ms: float) -> str:
    s = f"{t_ms:.3f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


@dataclasses.dataclass(frozen=True)
class Violation:
    """Where a motion breaks a limit: the worst sample of one joint for one kind of limit.

    kind: "joint range", "servo speed" or "servo range"; value at time_ms (ms) in deg, deg/s or
    servo units; lower/upper: the allowed interval (speed: lower None); samples: how many samples
    break it, first_ms..last_ms the first and last of them.
    """

    kind: str
    joint: str
    time_ms: float
    value: float
    lower: float | None
    upper: float
    samples: int
    first_ms: float
    last_ms: float
    servo_id: int | None = None

    def describe(self) -> str:
        span = f"({self.samples} samples from {_fmt_ms(self.first_ms)} to {_fmt_ms(self.last_ms)} ms)"
        if self.samples == 1:
            span = "(1 sample)"
        at = f"at {_fmt_ms(self.time_ms)} ms"
        if self.kind == "joint range":
            return (f"{self.joint} {at}: {self.value:.3f} deg, outside its joint range "
                    f"[{self.lower:g}, {self.upper:g}] deg {span}")
        if self.kind == "servo speed":
            return (f"{self.joint} {at}: {self.value:.1f} deg/s, over the servo speed limit "
                    f"{self.upper:.1f} deg/s {span}")
        return (f"servo {self.servo_id} ({self.joint}) {at}: {self.value:g} units, outside its range "
                f"[{self.lower:g}, {self.upper:g}] units {span}")


def _check_times(viaset: viapoints.ViaPointSet, step_ms: float) -> np.ndarray:
    times = np.asarray(viaset.times, np.float64)
    t0 = float(times[0])
    end = float(viaset.period) if viaset.loop else float(times[-1])
    n = int(math.floor((end - t0) * 1000.0 / step_ms + 1e-9))
    grid = t0 + (np.arange(n + 1) * step_ms) / 1000.0  # k ms is the double nearest k / 1000 s
    return np.union1d(np.union1d(grid[grid <= end], times), [end])


def _excursions(kind, names, ts_ms, values, bad, excess, lower, upper, servo_ids=None):
    out = []
    for j in np.flatnonzero(bad.any(axis=0)):
        idx = np.flatnonzero(bad[:, j])
        ex = excess[idx, j]
        worst = idx[int(np.flatnonzero(ex >= ex.max() - 1e-9)[0])]  # the first of (near-)ties
        out.append(Violation(
            kind=kind, joint=names[j], time_ms=float(ts_ms[worst]), value=float(values[worst, j]),
            lower=None if lower is None else float(lower[j]), upper=float(upper[j]),
            samples=int(idx.size), first_ms=float(ts_ms[idx[0]]), last_ms=float(ts_ms[idx[-1]]),
            servo_id=None if servo_ids is None else int(servo_ids[j]),
        ))
    return out


def check_motion(
    viaset: viapoints.ViaPointSet,
    joint_ranges_deg: Mapping[str, tuple],
    servo_map: ServoMap | None = None,
    step_ms: float = DEFAULT_CHECK_STEP_MS,
    speed_limit_rad_s: float = robot.SERVO_MAX_SPEED_RAD_S,
) -> tuple[list[Violation], dict]:
    """Check the trajectory of a set of all J joints (JOINT_NAMES order) against the limits.

    Samples ``viapoints.sample`` (float64) every ``step_ms`` over one cycle (loop: ``t0`` to the
    period, the seam included; otherwise ``t0`` to the last via-point), plus every via-point time.
    Returns (violations: joint range, then servo speed, then servo range, each in joint order;
    statistics for the export's ``checks`` block).
    """
    names = list(robot.JOINT_NAMES)
    if viaset.num_joints != len(names):
        raise ValueError(f"check_motion needs all {len(names)} joints, got {viaset.num_joints}")
    ts = _check_times(viaset, step_ms)
    with jax.enable_x64(True):
        v64 = dataclasses.replace(
            viaset,
            times=np.asarray(viaset.times, np.float64),
            angles=np.asarray(viaset.angles, np.float64),
            period=None if viaset.period is None else float(viaset.period),
        )
        ang, vel = viapoints.sample(v64, np.asarray(ts, np.float64), with_velocity=True)
        ang, vel = np.asarray(ang, np.float64), np.asarray(vel, np.float64)
    deg = np.rad2deg(ang)
    speed = np.abs(np.rad2deg(vel))
    ts_ms = ts * 1000.0
    lo = np.array([joint_ranges_deg[n][0] for n in names])
    hi = np.array([joint_ranges_deg[n][1] for n in names])
    limit = math.degrees(speed_limit_rad_s)

    excess = np.maximum(deg - hi, lo - deg)
    violations = _excursions("joint range", names, ts_ms, deg, excess > LIMIT_TOLERANCE_DEG, excess, lo, hi)
    over = speed - limit
    violations += _excursions("servo speed", names, ts_ms, speed, over > SPEED_TOLERANCE_DEG_S, over,
                              None, np.full(len(names), limit))
    stats = {
        "sample_step_ms": float(step_ms),
        "samples": int(ts.size),
        "checked_from_ms": _ms(float(ts[0])),
        "checked_to_ms": _ms(float(ts[-1])),
        "joint_ranges_deg": {n: [float(lo[j]), float(hi[j])] for j, n in enumerate(names)},
        "servo_speed_limit_deg_s": limit,
        "max_speed_deg_s": {n: round(float(speed[:, j].max()), 6) for j, n in enumerate(names)},
        "angle_extremes_deg": {
            n: [round(float(deg[:, j].min()), 6), round(float(deg[:, j].max()), 6)]
            for j, n in enumerate(names)
        },
    }
    if servo_map is not None:
        units = servo_map.to_units(deg)
        uex = np.maximum(units - servo_map.max, servo_map.min - units)
        violations += _excursions("servo range", names, ts_ms, units, uex > 0, uex,
                                  servo_map.min, servo_map.max, servo_map.ids)
        stats["servo_extremes"] = {
            n: [_plain_number(units[:, j].min()), _plain_number(units[:, j].max())]
            for j, n in enumerate(names)
        }
    return violations, stats


_KIND_PHRASE = {"joint range": "a joint range", "servo speed": "the servo speed limit",
                "servo range": "a servo range"}


def refusal_message(where: str, label: str, violations: Sequence[Violation], step_ms: float) -> str:
    """The one-line message of an :class:`ExportRefusedError`."""
    kinds = []
    for v in violations:
        if _KIND_PHRASE[v.kind] not in kinds:
            kinds.append(_KIND_PHRASE[v.kind])
    listed = [v.describe() for v in violations[:MAX_LISTED_VIOLATIONS]]
    if len(violations) > MAX_LISTED_VIOLATIONS:
        listed.append(f"and {len(violations) - MAX_LISTED_VIOLATIONS} more")
    return (f"{where}: export refused: run {label} breaks {' and '.join(kinds)}: "
            + "; ".join(listed) + f" (trajectory checked every {_fmt_ms(step_ms)} ms)")


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


def _is_scalar(x) -> bool:
    return x is None or isinstance(x, (bool, int, float, str))


def _is_flat(x) -> bool:
    if _is_scalar(x):
        return True
    if isinstance(x, list):
        return all(_is_scalar(v) for v in x)
    if isinstance(x, dict):
        return all(_is_scalar(v) or (isinstance(v, list) and all(map(_is_scalar, v))) for v in x.values())
    return False


def _dump(x, indent: int = 0, inline: bool = False) -> str:
    """JSON with one line per via-point row: flat lists (and flat dicts inside lists) stay on one line."""
    one_line = json.dumps(x, ensure_ascii=False, allow_nan=False)
    if _is_scalar(x) or (isinstance(x, list) and _is_flat(x)) or (
        _is_flat(x) and (inline or len(one_line) <= 140)
    ):
        return one_line
    pad = " " * (indent + 2)
    if isinstance(x, dict):
        if not x:
            return "{}"
        body = ",\n".join(f"{pad}{json.dumps(k)}: {_dump(v, indent + 2)}" for k, v in x.items())
        return "{\n" + body + "\n" + " " * indent + "}"
    body = ",\n".join(pad + _dump(v, indent + 2, inline=True) for v in x)
    return "[\n" + body + "\n" + " " * indent + "]"


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def _json_text(viaset, deg, times_ms, period_ms, metadata) -> str:
    doc: dict[str, Any] = {"name": viaset.name, "time_unit": "ms", "loop": viaset.loop}
    if viaset.loop:
        doc["period"] = period_ms
    doc["velocity_rule"] = viaset.velocity_rule
    if viaset.steps_per_cycle is not None:
        doc["steps_per_cycle"] = int(viaset.steps_per_cycle)
    doc["joints"] = list(robot.JOINT_NAMES)
    doc["viapoints"] = [{"time": float(t), "angles": [float(a) for a in row]}
                        for t, row in zip(times_ms, deg, strict=True)]
    doc["metadata"] = metadata
    return _dump(_jsonable(doc)) + "\n"


def _csv_text(viaset, deg, times_ms, period_ms, units, servo_info, metadata) -> str:
    names = list(robot.JOINT_NAMES)
    lines = [
        f"# mjx_imitation via-point export (format {FORMAT})",
        "# One row per via-point. Columns: time_ms = the via-point's time (milliseconds); then one",
        "# column per joint, named by the joint = its angle (degrees); then servo<id> = the same angle",
        "# in the robot's servo units for the servo with that id (see servo: below). Between",
        "# via-points each joint follows the cubic of the velocity rule (trajectory: below).",
        "# The '# key: value' lines hold one JSON value each (mjx_imitation.export.read_csv).",
    ]
    header = {
        "name": viaset.name,
        "time_unit": "ms",
        "angle_unit": "deg",
        "loop": viaset.loop,
        "period_ms": period_ms,
        "velocity_rule": viaset.velocity_rule,
        "trajectory": metadata["trajectory"],
        "steps_per_cycle": viaset.steps_per_cycle,
        "joints": names,
        "servo": servo_info,
        "checks": metadata["checks"],
        "provenance": metadata["provenance"],
        "robustness": metadata["robustness"],
    }
    for k, v in header.items():
        lines.append(f"# {k}: {json.dumps(_jsonable(v), ensure_ascii=False, allow_nan=False)}")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time_ms", *names, *(f"servo{int(i)}" for i in servo_info["ids"])])
    for t, row, urow in zip(times_ms, deg, units, strict=True):
        w.writerow([repr(float(t)), *(repr(float(a)) for a in row),
                    *(repr(_plain_number(u)) for u in urow)])
    return "\n".join(lines) + "\n" + buf.getvalue()


def read_csv(path) -> dict:
    """Read an exported CSV: the ``# key: value`` header entries plus ``columns``, ``time_ms`` [K],
    ``angles_deg`` [K, J] and ``servo_units`` [K, J] (NumPy float64)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileError(path, "file not found") from None
    meta: dict[str, Any] = {}
    table = []
    for n, line in enumerate(text.splitlines(), start=1):
        if line.startswith("#"):
            key, sep, value = line[1:].strip().partition(": ")
            if sep and key.isidentifier():
                try:
                    meta[key] = json.loads(value)
                except json.JSONDecodeError:
                    raise InputFileError(path, f"header entry {key!r} is not one JSON value", n) from None
            continue
        if line.strip():
            table.append(line)
    rows = list(csv.reader(table))
    if not rows:
        raise InputFileError(path, "no header row")
    columns = rows[0]
    joints = meta.get("joints", list(robot.JOINT_NAMES))
    J = len(joints)
    if columns[0] != "time_ms" or columns[1:1 + J] != list(joints) or len(columns) != 1 + 2 * J:
        raise InputFileError(path, "unexpected columns (expected time_ms, the joints, servo<id>...)")
    data = np.array([[float(v) for v in r] for r in rows[1:]], dtype=np.float64).reshape(-1, 1 + 2 * J)
    meta.update(columns=columns, time_ms=data[:, 0], angles_deg=data[:, 1:1 + J],
                servo_units=data[:, 1 + J:])
    return meta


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
) -> dict:
    """Write the via-points of one run of a checkpoint to ``out`` (formats: module docstring).

    Args:
      source: a run directory, ``DIR/checkpoints`` or ``DIR/checkpoints/<step>``.
      out: the file to write (``.json`` for JSON).
      fmt: "json" or "csv"; None: from ``out``'s suffix.
      run: a ``--run`` selector (None: the best final E_M).
      servo_map: a servo map path or :class:`ServoMap` (None: configs/servo_map.yaml).
      check_step_ms: the sampling step of the limit checks (ms), in (0, 10].

    Returns a summary dict (out, format, run, selected_by, step, update, viapoints, joints,
    period_ms, max_speed_deg_s, speed_limit_deg_s, e_m).

    Raises:
      ExportRefusedError: the motion breaks a joint range, the servo speed limit or a servo range
        (nothing is written).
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
    if violations:
        raise ExportRefusedError(refusal_message(str(source), label, violations, step_ms), violations)

    from mjx_imitation import playback, robustness

    seconds = playback.default_seconds(ckpt.layout.base, ckpt.cfg.trial.walking_steps)
    grid = robustness.viaset_grid_falls(ckpt.cfg.physics, viaset, seconds)
    units = smap.to_units(deg)
    servo_info = smap.describe()
    metadata = {
        "format": FORMAT,
        "units": {"time": "ms", "angles": "deg", "servo": smap.units},
        "trajectory": TRAJECTORY[viaset.velocity_rule],
        "servo": {**servo_info, "viapoints": [[_plain_number(u) for u in row] for row in units]},
        "checks": checks,
        "provenance": _provenance(ckpt, index, how),
        "robustness": {"seconds": seconds, **grid.to_json()},
    }
    if fmt == "json":
        text = _json_text(viaset, deg, times_ms, period_ms, metadata)
    else:
        text = _csv_text(viaset, deg, times_ms, period_ms, units, servo_info, metadata)
    _write_atomic(out, text)
    speeds = checks["max_speed_deg_s"]
    fastest = max(speeds, key=speeds.get)
    e_m = None if ckpt.metrics is None else _jsonable(float(ckpt.metrics["e_m"][index]))
    return {
        "out": str(out),
        "format": fmt,
        "run": label,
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
        "robustness_fall_fraction": grid.fall_fraction,
        "robustness_points": int(grid.fell.size),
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
