"""The servo map: joint angles (degrees) to a robot's servo units (``configs/servo_map.yaml``).

Format and conventions: ``docs/export_format.md``.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mjx_imitation import package_data, robot, viapoint_files
from mjx_imitation.errors import InputFileError

DEFAULT_SERVO_MAP = package_data.servo_map()  # mjx_imitation/configs/servo_map.yaml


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
    data = viapoint_files.read_mapping(path)
    if not isinstance(data, Mapping):
        raise InputFileError(
            path, f"expected a mapping with 'joints' at the top level, got {viapoint_files.type_name(data)}"
        )
    viapoint_files.check_keys(path, None, data, _MAP_KEYS)
    for key in ("robot", "units"):
        if key in data and not isinstance(data[key], str):
            raise InputFileError(path, f"expected a string, got {viapoint_files.type_name(data[key])}", key)
    integer = data.get("integer_units", True)
    if not isinstance(integer, bool):
        raise InputFileError(
            path, f"expected true or false, got {viapoint_files.type_name(integer)}", "integer_units"
        )
    defaults = data.get("defaults", {})
    if not isinstance(defaults, Mapping):
        raise InputFileError(path, f"expected a mapping, got {viapoint_files.type_name(defaults)}", "defaults")
    viapoint_files.check_keys(path, "defaults", defaults, _JOINT_FIELDS[1:])
    if "joints" not in data:
        raise InputFileError(path, "missing field 'joints'")
    joints = data["joints"]
    if not isinstance(joints, Mapping):
        raise InputFileError(
            path, f"expected a mapping joint name -> servo, got {viapoint_files.type_name(joints)}", "joints"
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
            raise InputFileError(path, f"expected a mapping, got {viapoint_files.type_name(entry)}", where)
        viapoint_files.check_keys(path, where, entry, _JOINT_FIELDS)
        merged = {**defaults, **entry}
        for f in _JOINT_FIELDS:
            if f not in merged:
                raise InputFileError(path, f"missing field {f!r} (not in defaults either)", where)
        sid = merged["id"]
        if isinstance(sid, bool) or not isinstance(sid, int) or sid < 0:
            shown = repr(sid) if isinstance(sid, (int, float, str)) else viapoint_files.type_name(sid)
            raise InputFileError(path, f"expected an integer >= 0, got {shown}", f"{where}.id")
        if sid in seen_ids:
            raise InputFileError(path, f"servo id {sid} is also the id of {seen_ids[sid]}", f"{where}.id")
        seen_ids[sid] = name
        direction = merged["direction"]
        if isinstance(direction, bool) or direction not in (1, -1):
            shown = (repr(direction) if isinstance(direction, (int, float, str))
                     else viapoint_files.type_name(direction))
            raise InputFileError(path, f"expected 1 or -1, got {shown}", f"{where}.direction")
        nums = {
            f: viapoint_files.number(path, f"{where}.{f}", merged[f])
            for f in ("zero_offset_deg", "units_per_deg", "center", "min", "max")
        }
        if not nums["units_per_deg"] > 0:
            raise InputFileError(
                path, f"must be > 0, got {viapoint_files.format_number(nums['units_per_deg'])}", f"{where}.units_per_deg"
            )
        if not nums["min"] < nums["max"]:
            raise InputFileError(
                path,
                f"min {viapoint_files.format_number(nums['min'])} must be below max {viapoint_files.format_number(nums['max'])}",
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
