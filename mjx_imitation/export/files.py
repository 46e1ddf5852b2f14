"""The export's file writers (JSON via-point file, CSV table) and ``read_csv``; formats in
``docs/export_format.md``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from mjx_imitation import robot
from mjx_imitation.errors import InputFileError
from mjx_imitation.servo_map import _plain_number

FORMAT = "mjx_imitation.export/1"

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

def _ms(t_seconds: float) -> float:
    """Milliseconds as a short decimal: the shortest one (at most 9 decimals) whose value / 1000
    is ``t_seconds`` exactly, else ``t_seconds * 1000`` rounded to 9 decimals (1 ulp away)."""
    t = float(t_seconds)
    for digits in range(10):
        c = round(t * 1000.0, digits) + 0.0
        if c / 1000.0 == t:
            return c
    return round(t * 1000.0, 9) + 0.0
