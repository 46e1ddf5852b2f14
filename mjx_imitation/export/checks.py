"""Limit checks of an exported motion: joint ranges, the servo speed limit, servo ranges.

The cubic trajectory is sampled every ``step_ms`` and each joint's worst excursion per kind of
limit is reported (:class:`Violation`); ``docs/export_format.md``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np

import jax

from mjx_imitation import robot, viapoints
from mjx_imitation.export.files import _ms
from mjx_imitation.servo_map import ServoMap, _plain_number

LIMIT_TOLERANCE_DEG = 1e-9  # trajectory checks (float64): beyond the range by more is refused
SPEED_TOLERANCE_DEG_S = 1e-6
DEFAULT_CHECK_STEP_MS = 1.0
MAX_LISTED_VIOLATIONS = 8


# --------------------------------------------------------------------------------------------
# Checks
# --------------------------------------------------------------------------------------------


def format_ms(t_ms: float) -> str:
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
        span = f"({self.samples} samples from {format_ms(self.first_ms)} to {format_ms(self.last_ms)} ms)"
        if self.samples == 1:
            span = "(1 sample)"
        at = f"at {format_ms(self.time_ms)} ms"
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
    limit = math.degrees(robot.SERVO_MAX_SPEED_RAD_S)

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
            + "; ".join(listed) + f" (trajectory checked every {format_ms(step_ms)} ms)")
