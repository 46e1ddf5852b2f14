"""The via-point set that an export writes: one run's parameters as rounded degrees and ms times.

One builder for :mod:`mjx_imitation.export` (the file) and :mod:`mjx_imitation.robustness` (the
report's friction x gain grid), so both play the same via-points. Pure numpy; no files.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from mjx_imitation import robot, viapoints
from mjx_imitation.export.files import _ms

ANGLE_DECIMALS = 6  # exported degrees are rounded to 1e-6 deg
CLAMP_TOLERANCE_DEG = 1e-5  # float32 rounding of a parameter clipped at its bound

__all__ = ["ANGLE_DECIMALS", "CLAMP_TOLERANCE_DEG", "export_angles_deg", "exported_viaset"]


def export_angles_deg(angles_rad, joint_ranges_deg: Mapping[str, tuple]) -> np.ndarray:
    """Degrees ``[K, J]`` as exported: rounded to 1e-6 deg; values at most CLAMP_TOLERANCE_DEG
    outside their joint range (float32 rounding of a clipped parameter) set to the bound."""
    deg = np.round(np.rad2deg(np.asarray(angles_rad, np.float64)), ANGLE_DECIMALS) + 0.0
    lo = np.array([joint_ranges_deg[n][0] for n in robot.JOINT_NAMES])
    hi = np.array([joint_ranges_deg[n][1] for n in robot.JOINT_NAMES])
    deg = np.where((deg < lo) & (deg >= lo - CLAMP_TOLERANCE_DEG), lo, deg)
    deg = np.where((deg > hi) & (deg <= hi + CLAMP_TOLERANCE_DEG), hi, deg)
    return deg


def exported_viaset(layout, theta, joint_ranges_deg: Mapping[str, tuple], name: str = "exported"):
    """The via-point set that an export of parameters ``theta`` [P] (rad) writes, with its degrees
    [K, J], times (ms) [K] and period (ms, None unless a loop): float64, angles rounded as exported
    (:func:`export_angles_deg`), times through their ms form. The one builder of it, so the
    report's robustness replay (``robustness.replay_theta``) plays what ``export`` writes and plays."""
    base = layout.base
    deg = export_angles_deg(layout.angles_of(theta), joint_ranges_deg)
    times_ms = np.array([_ms(t) for t in np.asarray(base.times, np.float64)])
    period_ms = _ms(float(base.period)) if base.loop else None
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
