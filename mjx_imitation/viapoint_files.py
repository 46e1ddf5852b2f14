"""Via-point files: JSON and YAML, read and written (the file format of :mod:`mjx_imitation.viapoints`).

File format
-----------
JSON (``.json``) or YAML (``.yaml``/``.yml``), chosen by the file's suffix; the same keys in both::

    # angles in degrees, times in seconds (or milliseconds with time_unit: ms)
    name: walk                  # optional, default: the file's stem
    motion: walk                # optional, default: the name. The motion this set performs, the
                                #   label segmentation gives (several styles of one motion, e.g.
                                #   wave_right and wave_right_sweep, share it)
    time_unit: s                # optional, default s; or ms: every time and the period are in
                                #   milliseconds (the loader divides them by 1000)
    loop: true                  # optional, default false. A loopable cycle: after the last
                                #   via-point the motion returns smoothly to via-point 0
    period: 1.2                 # required if loop is true, forbidden otherwise: the time at which
                                #   via-point 0 repeats; must exceed the last via-point's time.
                                #   The cycle lasts period - viapoints[0].time seconds.
    velocity_rule: neighbours   # optional, default neighbours; or zero (see viapoint_velocities)
    steps_per_cycle: 2          # optional metadata: walking steps per cycle (positive integer)
    joints: [left_hip_pitch, left_knee_pitch]   # the columns of `angles`, model joint names
    viapoints:                  # at least one; times >= 0, strictly increasing
      - {time: 0.0, angles: [0.0, 10.0]}        # one angle (degrees) per entry of `joints`
      - {time: 0.6, angles: [-5.0, 35.5]}
    metadata: {}                # optional: any mapping, not interpreted (e.g. the provenance and
                                #   servo units of an export, mjx_imitation.export); save omits it

Joints of the model that ``joints`` does not list take the value of the ``default_deg`` pose given
to :func:`load` (zeros by default). No other keys are allowed, at the top level or in a via-point,
so a misspelt key is an error rather than silently ignored. Numbers may be integers or floats (YAML
``1e-3`` is read as a float); booleans are not numbers; NaN and infinities are rejected. A motion
lasts at most ``resources.MOTION_MAX_SECONDS`` (1 h): the last via-point's time and a loop's period.

Every problem raises :class:`~mjx_imitation.errors.InputFileError` with a message naming the file
and the entry, for example::

    walk.yaml: viapoints[3].angles[2] (left_knee_pitch): 130.0 deg outside joint range [-5.0, 120.0]

:func:`save` writes the same format (one via-point per line, degrees rounded to 1e-10 deg, times
and period exactly), so ``load(save(v))`` reproduces ``v`` to better than 1e-9 deg.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mjx_imitation import resources
from mjx_imitation.errors import InputFileError
from mjx_imitation.viapoints import VELOCITY_RULES, ViaPointSet

__all__ = ["load", "save", "read_mapping", "check_keys", "number", "format_number", "type_name", "TIME_UNITS"]

_TOP_KEYS = ("name", "loop", "period", "velocity_rule", "steps_per_cycle", "joints", "viapoints")
_OPTIONAL_TOP_KEYS = ("time_unit", "metadata", "motion")  # allowed too; not listed in unknown-key messages
TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1000.0}  # time_unit -> file units per second
_VIAPOINT_KEYS = ("time", "angles")
_SUFFIXES = {".json": "json", ".yaml": "yaml", ".yml": "yaml"}


class _DuplicateJsonKey(Exception):
    pass


def _json_pairs(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateJsonKey(key)
        out[key] = value
    return out


def _format_of(path: Path) -> str:
    fmt = _SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise InputFileError(
            path, f"unsupported file suffix {path.suffix!r} (expected .json, .yaml or .yml)"
        )
    return fmt


def read_mapping(path: Path):
    fmt = _format_of(path)
    resources.check_input_file(path, resources.MOTION_FILE_MAX_BYTES, "via-point")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileError(path, "file not found") from None
    except UnicodeDecodeError:
        raise InputFileError(path, "not UTF-8 text") from None
    except OSError as e:
        raise InputFileError(path, f"cannot read: {e.strerror or e}") from None
    if fmt == "json":
        try:
            return json.loads(text, object_pairs_hook=_json_pairs)
        except json.JSONDecodeError as e:
            raise InputFileError(
                path, f"invalid JSON: {e.msg} (column {e.colno})", e.lineno
            ) from None
        except _DuplicateJsonKey as e:
            raise InputFileError(path, f"invalid JSON: duplicate key {e.args[0]!r}") from None
        except Exception as e:  # noqa: BLE001 (nesting too deep, an integer too long, ...)
            raise InputFileError(path, f"invalid JSON: {resources.parse_failure(e)}") from None
    try:
        return yaml.load(text, Loader=resources.StrictYamlLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        problem = e.problem or e.context or "syntax error"
        raise InputFileError(
            path, f"invalid YAML: {problem}", mark.line + 1 if mark else None
        ) from None
    except yaml.YAMLError as e:
        raise InputFileError(path, f"invalid YAML: {e}") from None
    except Exception as e:  # noqa: BLE001 (nesting too deep, an integer too long, ...)
        raise InputFileError(path, f"invalid YAML: {resources.parse_failure(e)}") from None


def type_name(x) -> str:
    if x is None:
        return "null"
    if isinstance(x, bool):
        return "a boolean"
    if isinstance(x, (int, float)):
        return "a number"
    if isinstance(x, str):
        return "a string"
    if isinstance(x, Mapping):
        return "a mapping"
    if isinstance(x, (list, tuple)):
        return "a list"
    return type(x).__name__


def format_number(x) -> str:
    return repr(float(x))


def number(path, where: str, x, what: str = "a number") -> float:
    """A finite float, or InputFileError."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        shown = repr(x) if isinstance(x, str) else type_name(x)
        raise InputFileError(path, f"expected {what}, got {shown}", where)
    v = float(x)
    if not math.isfinite(v):
        raise InputFileError(path, f"not finite ({v!r})", where)
    return v


def check_keys(path, where, data: Mapping, allowed: Sequence[str], also: Sequence[str] = ()):
    for key in data:
        if key not in allowed and key not in also:
            near = difflib.get_close_matches(str(key), tuple(allowed) + tuple(also), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise InputFileError(
                path, f"unknown key {key!r} (expected {', '.join(allowed)}){hint}", where
            )


def _range_table(joint_names, joint_ranges_deg):
    table = {}
    if joint_ranges_deg is None:
        return table
    for name, rng in joint_ranges_deg.items():
        lo, hi = (float(v) for v in rng)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise ValueError(f"joint range of {name!r} must be (lo, hi) with lo <= hi, got {rng!r}")
        table[name] = (lo, hi)
    return table


def _default_pose(joint_names, default_deg) -> np.ndarray:
    num = len(joint_names)
    if default_deg is None:
        return np.zeros(num)
    if isinstance(default_deg, Mapping):
        unknown = [k for k in default_deg if k not in joint_names]
        if unknown:
            raise ValueError(f"default_deg names unknown joints {unknown}")
        return np.array([float(default_deg.get(n, 0.0)) for n in joint_names])
    pose = np.asarray(default_deg, dtype=np.float64)
    if pose.shape != (num,):
        raise ValueError(
            f"default_deg must have {num} values (one per joint), got shape {pose.shape}"
        )
    return pose


def load(
    path,
    joint_names: Sequence[str],
    joint_ranges_deg: Mapping[str, tuple[float, float]] | None = None,
    default_deg: Mapping[str, float] | Sequence[float] | None = None,
) -> ViaPointSet:
    """Read and validate a via-point file (format: module docstring).

    Args:
      path: a ``.json``, ``.yaml`` or ``.yml`` file.
      joint_names: the model's J joints, in the order of the returned ``angles`` columns.
      joint_ranges_deg: ``name -> (lo, hi)`` in degrees, inclusive; joints without an entry (or
        all, if ``None``) are not range-checked.
      default_deg: pose (degrees) for the joints the file does not list: a mapping
        ``name -> deg`` (missing names 0) or J values in ``joint_names`` order; ``None``: zeros.

    Returns:
      A :class:`ViaPointSet` with float64 NumPy ``times[K]`` and ``angles[K, J]`` in radians.

    Raises:
      InputFileError: the file is missing, unparsable or invalid (the message names the entry).
      ValueError: the arguments themselves are inconsistent.
    """
    path = Path(path)
    joint_names = [str(n) for n in joint_names]
    if len(set(joint_names)) != len(joint_names):
        raise ValueError("joint_names has duplicates")
    ranges = _range_table(joint_names, joint_ranges_deg)
    pose = _default_pose(joint_names, default_deg)
    data = read_mapping(path)
    return _parse(path, data, joint_names, ranges, pose)


def _parse(path: Path, data, joint_names, ranges, pose) -> ViaPointSet:
    """The via-point set that the mapping ``data`` read from ``path`` describes (format: module
    docstring), checked step by step in the order the format lists its keys; the first problem
    raises InputFileError."""
    _check_top_level(path, data)
    name, motion = _name_and_motion(path, data)
    per_second = _time_unit(path, data)
    _check_metadata(path, data)
    loop, period = _loop_and_period(path, data)
    rule = _velocity_rule(path, data)
    steps = _steps_per_cycle(path, data)
    joints, columns = _joint_columns(path, data["joints"], joint_names)
    _check_unlisted_defaults(path, joint_names, pose, ranges, set(joints))
    vps = _viapoint_list(path, data["viapoints"])
    times, angles_deg = _viapoint_rows(path, vps, joints, columns, ranges, pose)
    if loop:
        _check_period_after_last(path, period, times)
    _check_duration(path, times, period, per_second, data.get("time_unit", "s"))
    if per_second != 1.0:  # division (not * 1e-3): exact for times written as seconds * 1000
        times = times / per_second
        period = None if period is None else period / per_second
    return ViaPointSet(
        times=times,
        angles=np.deg2rad(angles_deg),
        period=period,
        loop=loop,
        velocity_rule=rule,
        name=name,
        steps_per_cycle=steps,
        motion=None if motion in (None, name) else motion,
    )


def _check_top_level(path: Path, data) -> None:
    """Checks that ``data`` is a non-empty mapping whose keys are all known and that it has the
    two required keys, ``joints`` and ``viapoints``."""
    if data is None:
        raise InputFileError(path, "empty file (expected a mapping with joints and viapoints)")
    if not isinstance(data, Mapping):
        raise InputFileError(path, f"expected a mapping at the top level, got {type_name(data)}")
    check_keys(path, None, data, _TOP_KEYS, _OPTIONAL_TOP_KEYS)
    for key in ("joints", "viapoints"):
        if key not in data:
            raise InputFileError(path, f"missing field {key!r}")


def _name_and_motion(path: Path, data: Mapping) -> tuple[str, str | None]:
    """Checks ``name`` (default: the file's stem) and the optional ``motion`` are non-empty
    strings; returns ``(name, motion)``, motion None when absent."""
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise InputFileError(path, f"expected a non-empty string, got {type_name(name)}", "name")
    motion = data.get("motion")
    if motion is not None and (not isinstance(motion, str) or not motion):
        raise InputFileError(
            path, f"expected a non-empty string, got {type_name(motion)}", "motion"
        )
    return name, motion


def _time_unit(path: Path, data: Mapping) -> float:
    """Checks ``time_unit`` (default ``s``) is one of :data:`TIME_UNITS`; returns its file units
    per second."""
    unit = data.get("time_unit", "s")
    if not (isinstance(unit, str) and unit in TIME_UNITS):
        shown = repr(unit) if isinstance(unit, str) else type_name(unit)
        raise InputFileError(path, f"unknown unit {shown} (expected 's' or 'ms')", "time_unit")
    return TIME_UNITS[unit]


def _check_metadata(path: Path, data: Mapping) -> None:
    """Checks the optional ``metadata`` is a mapping (its contents are not interpreted)."""
    metadata = data.get("metadata", {})
    if not isinstance(metadata, Mapping):
        raise InputFileError(path, f"expected a mapping, got {type_name(metadata)}", "metadata")


def _loop_and_period(path: Path, data: Mapping) -> tuple[bool, float | None]:
    """Checks ``loop`` (default false) is a boolean and ``period`` is a finite number given
    exactly when loop is true; returns ``(loop, period)``, period None when not looping (in file
    time units; that it exceeds the last time is checked after the via-points)."""
    loop = data.get("loop", False)
    if not isinstance(loop, bool):
        raise InputFileError(path, f"expected true or false, got {type_name(loop)}", "loop")
    period = None
    if loop:
        if "period" not in data:
            raise InputFileError(path, "missing field 'period' (required when loop is true)")
        period = number(path, "period", data["period"])
    elif "period" in data:
        raise InputFileError(path, "only allowed when loop is true", "period")
    return loop, period


def _velocity_rule(path: Path, data: Mapping) -> str:
    """Checks ``velocity_rule`` (default ``neighbours``) is one of VELOCITY_RULES; returns it."""
    rule = data.get("velocity_rule", "neighbours")
    if rule not in VELOCITY_RULES:
        shown = repr(rule) if isinstance(rule, str) else type_name(rule)
        raise InputFileError(
            path, f"unknown rule {shown} (expected 'neighbours' or 'zero')", "velocity_rule"
        )
    return rule


def _steps_per_cycle(path: Path, data: Mapping) -> int | None:
    """Checks the optional ``steps_per_cycle`` is a positive integer (not a boolean); returns it,
    or None when absent."""
    steps = data.get("steps_per_cycle")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        shown = repr(steps) if isinstance(steps, (int, float, str)) else type_name(steps)
        raise InputFileError(path, f"expected a positive integer, got {shown}", "steps_per_cycle")
    return steps


def _joint_columns(path: Path, joints, joint_names) -> tuple[list, list[int]]:
    """Checks ``joints`` is a list of distinct names of the model's joints (an unknown name gets
    a did-you-mean hint); returns ``(joints, columns)``: the list itself and, for each entry, its
    column in ``joint_names`` order."""
    if not isinstance(joints, list):
        raise InputFileError(
            path, f"expected a list of joint names, got {type_name(joints)}", "joints"
        )
    index = {n: i for i, n in enumerate(joint_names)}
    columns: list[int] = []
    first_seen: dict[str, int] = {}
    for c, jn in enumerate(joints):
        where = f"joints[{c}]"
        if not isinstance(jn, str):
            raise InputFileError(path, f"expected a joint name, got {type_name(jn)}", where)
        if jn not in index:
            near = difflib.get_close_matches(jn, joint_names, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise InputFileError(path, f"unknown joint {jn!r}{hint}", where)
        if jn in first_seen:
            raise InputFileError(
                path, f"duplicate joint {jn!r} (also joints[{first_seen[jn]}])", where
            )
        first_seen[jn] = c
        columns.append(index[jn])
    return joints, columns


def _check_unlisted_defaults(path: Path, joint_names, pose, ranges, listed: set) -> None:
    """Checks that every range-checked joint the file does not list (so left at the default
    pose) has its default inside its range; the error names ``joints``."""
    for n, v in zip(joint_names, pose, strict=True):
        if n not in listed and n in ranges:
            lo, hi = ranges[n]
            if not lo <= v <= hi:
                raise InputFileError(
                    path,
                    f"joint {n!r} is not listed and its default {format_number(v)} deg is outside joint "
                    f"range [{format_number(lo)}, {format_number(hi)}]",
                    "joints",
                )


def _viapoint_list(path: Path, vps) -> list:
    """Checks ``viapoints`` is a non-empty list; returns it."""
    if not isinstance(vps, list):
        raise InputFileError(
            path, f"expected a list of via-points, got {type_name(vps)}", "viapoints"
        )
    if not vps:
        raise InputFileError(path, "empty list (at least one via-point is needed)", "viapoints")
    return vps


def _viapoint_rows(path: Path, vps: list, joints: list, columns, ranges, pose):
    """Checks each via-point in turn (keys, then time, then angles); returns ``(times[K],
    angles_deg[K, J])`` as float64 arrays in file time units and degrees, the joints the file
    does not list at ``pose``."""
    times = np.empty(len(vps))
    angles_deg = np.tile(pose, (len(vps), 1))
    for k, vp in enumerate(vps):
        where = f"viapoints[{k}]"
        _check_viapoint_keys(path, where, vp)
        times[k] = _viapoint_time(path, where, vp["time"], times[:k])
        row = _viapoint_angles(path, where, vp["angles"], joints, ranges)
        for c, v in zip(columns, row, strict=True):
            angles_deg[k, c] = v
    return times, angles_deg


def _check_viapoint_keys(path: Path, where: str, vp) -> None:
    """Checks via-point ``vp`` is a mapping with exactly the keys ``time`` and ``angles``."""
    if not isinstance(vp, Mapping):
        raise InputFileError(
            path, f"expected a mapping with 'time' and 'angles', got {type_name(vp)}", where
        )
    check_keys(path, where, vp, _VIAPOINT_KEYS)
    for key in _VIAPOINT_KEYS:
        if key not in vp:
            raise InputFileError(path, f"missing field {key!r}", where)


def _viapoint_time(path: Path, where: str, x, earlier: np.ndarray) -> float:
    """Checks a via-point's time is a finite number, >= 0 and after the last of the ``earlier``
    via-points' times; returns it as a float."""
    t = number(path, f"{where}.time", x)
    if t < 0:
        raise InputFileError(path, f"{format_number(t)} is negative (times are >= 0)", f"{where}.time")
    k = len(earlier)
    if k > 0 and not t > earlier[k - 1]:
        raise InputFileError(
            path,
            f"{format_number(t)} is not after viapoints[{k - 1}].time {format_number(earlier[k - 1])} "
            "(times must increase strictly)",
            f"{where}.time",
        )
    return t


def _viapoint_angles(path: Path, where: str, row, joints: list, ranges) -> list[float]:
    """Checks a via-point's angles are a list of one finite number per entry of ``joints``, each
    inside its joint's range where one is given; returns them as floats (degrees)."""
    if not isinstance(row, list):
        raise InputFileError(
            path, f"expected a list of angles, got {type_name(row)}", f"{where}.angles"
        )
    if len(row) != len(joints):
        raise InputFileError(
            path,
            f"expected {len(joints)} values (one per entry of joints), got {len(row)}",
            f"{where}.angles",
        )
    values = []
    for c, x in enumerate(row):
        jn = joints[c]
        awhere = f"{where}.angles[{c}] ({jn})"
        v = number(path, awhere, x, "an angle in degrees")
        if jn in ranges:
            lo, hi = ranges[jn]
            if not lo <= v <= hi:
                raise InputFileError(
                    path, f"{format_number(v)} deg outside joint range [{format_number(lo)}, {format_number(hi)}]", awhere
                )
        values.append(v)
    return values


def _check_period_after_last(path: Path, period: float, times: np.ndarray) -> None:
    """Checks a loop's ``period`` exceeds the last via-point's time (both in file time units)."""
    if not period > times[-1]:
        raise InputFileError(
            path,
            f"{format_number(period)} must exceed the last via-point time "
            f"{format_number(times[-1])} (viapoints[{len(times) - 1}].time)",
            "period",
        )


def _check_duration(path: Path, times: np.ndarray, period: float | None, per_second: float,
                    unit: str) -> None:
    """Checks the last via-point's time and a loop's period (file time units) are within
    resources.MOTION_MAX_SECONDS."""
    limit = resources.MOTION_MAX_SECONDS
    shown = f"{limit * per_second:.10g} {unit} ({limit / 3600:g} h)"
    if times[-1] > limit * per_second:
        raise InputFileError(path, f"{format_number(times[-1])} {unit} is later than the {shown} a "
                             "motion may last", f"viapoints[{len(times) - 1}].time")
    if period is not None and period > limit * per_second:
        raise InputFileError(path, f"{format_number(period)} {unit} is longer than the {shown} a "
                             "motion's cycle may last", "period")


_YAML_PLAIN = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")


def _yaml_str(s: str) -> str:
    if _YAML_PLAIN.fullmatch(s) and yaml.load(s, Loader=resources.StrictYamlLoader) == s:  # noqa: S506
        return s
    return json.dumps(s, ensure_ascii=False)


def _float_text(x: float, fmt: str) -> str:
    r = repr(float(x) + 0.0)  # + 0.0: no "-0.0"
    if fmt == "yaml" and "e" in r:
        mant, exp = r.split("e")
        if "." not in mant:
            mant += ".0"  # YAML 1.1 readers need a dot: 1e-05 -> 1.0e-05
        r = f"{mant}e{exp}"
    return r


def save(path, viaset: ViaPointSet, joint_names: Sequence[str]) -> None:
    """Write ``viaset`` (one set, not a batch) to ``path`` in the format :func:`load` reads.

    All J joints are written, in ``joint_names`` order; angles in degrees rounded to 1e-10 deg,
    times and period exactly (shortest round-trip decimal).
    """
    path = Path(path)
    fmt = _format_of(path)
    times = np.asarray(viaset.times, dtype=np.float64)
    angles = np.asarray(viaset.angles, dtype=np.float64)
    joint_names = [str(n) for n in joint_names]
    if times.ndim != 1 or angles.shape != (times.shape[0], len(joint_names)):
        raise ValueError(
            f"save needs one set with angles [K, {len(joint_names)}] matching joint_names; "
            f"got times {times.shape}, angles {angles.shape}"
        )
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(angles))):
        raise ValueError("cannot save non-finite times or angles")
    deg = [[round(float(v), 10) for v in row] for row in np.rad2deg(angles)]

    header: list[tuple[str, Any]] = [("name", viaset.name)]
    if viaset.motion is not None and viaset.motion != viaset.name:
        header.append(("motion", viaset.motion))
    header.append(("loop", viaset.loop))
    if viaset.loop:
        header.append(("period", float(np.asarray(viaset.period, dtype=np.float64))))
    header.append(("velocity_rule", viaset.velocity_rule))
    if viaset.steps_per_cycle is not None:
        header.append(("steps_per_cycle", int(viaset.steps_per_cycle)))

    def value(v, f):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            return _float_text(v, f)
        return _yaml_str(v) if f == "yaml" else json.dumps(v, ensure_ascii=False)

    def row_text(t, row, f):
        nums = ", ".join(_float_text(v, f) for v in row)
        if f == "yaml":
            return f"{{time: {_float_text(t, f)}, angles: [{nums}]}}"
        return f'{{"time": {_float_text(t, f)}, "angles": [{nums}]}}'

    if fmt == "yaml":
        lines = [
            "# mjx_imitation via-points: times in seconds, angles in degrees (columns: joints)"
        ]
        lines += [f"{k}: {value(v, fmt)}" for k, v in header]
        lines.append(f"joints: [{', '.join(_yaml_str(n) for n in joint_names)}]")
        lines.append("viapoints:")
        lines += [f"  - {row_text(t, row, fmt)}" for t, row in zip(times, deg, strict=True)]
        text = "\n".join(lines) + "\n"
    else:
        lines = ["{"]
        lines += [f"  {json.dumps(k)}: {value(v, fmt)}," for k, v in header]
        lines.append(f'  "joints": {json.dumps(joint_names, ensure_ascii=False)},')
        lines.append('  "viapoints": [')
        rows = [f"    {row_text(t, row, fmt)}" for t, row in zip(times, deg, strict=True)]
        lines.append(",\n".join(rows))
        lines.append("  ]")
        lines.append("}")
        text = "\n".join(lines) + "\n"
    path.write_text(text, encoding="utf-8")
