"""The demonstrator's motions: :data:`MOTIONS`, a registry of one :class:`Motion` record each (its
name, period, options, sway, the joint-angle curves it performs), and the curves themselves (the
gait tables of a walk, a wave, a bow, quiet standing), in degrees in the tables, radians out.

A record's name is also the robot's repertoire module of that motion (``playback``): the packaged
via-point file of the same name in ``assets/motions``, or the record's own ``viapoints`` file. A
new motion is a :class:`Motion` given to ``MOTIONS.register`` (or ``MOTIONS.registered`` in a
``with`` block): scripts may perform it, its frames carry its name as ground truth, and with a
via-point file the segmentation's repertoire recognises it.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from mjx_imitation.registry import Registry


@dataclasses.dataclass(frozen=True)
class Motion:
    """One motion of the demonstrator (and the robot's module of the same name).

    name: the Segment's ``motion`` and the ground-truth label of its frames.
    pose: ``pose(segment, tau, phase, blend_s) -> {angle: [M] rad}``, the motion's own joint
      angles at the M frames where a segment of it is active: tau [M] segment times (s), phase
      [M] cycle phase (cycles) of a periodic motion (None otherwise), blend_s the segment's
      blend-in (s). Every name of :data:`ANGLES` must be present (start from
      :func:`stand_pose`).
    period_s: the default cycle period (s) of a periodic motion; None: not periodic.
    params: the options a Segment's ``params`` may set, with their defaults.
    sway_weight: how much of the quiet-standing sway the motion carries (0..1).
    travels: the pelvis moves forward at stride / period (a walk).
    viapoints: the robot's via-point file of this motion, a repertoire module; None: the
      packaged file ``assets/motions/<name>.yaml`` where there is one.
    """

    name: str
    pose: Callable
    period_s: float | None = None
    params: Mapping[str, float] = dataclasses.field(default_factory=dict)
    sway_weight: float = 1.0
    travels: bool = False
    viapoints: Path | None = None

    @property
    def periodic(self) -> bool:
        return self.period_s is not None


_D = math.pi / 180.0


# ----------------------------------------------------------------------------------------------
# Gait curves (sagittal thigh and knee angles over a cycle; 0 = heel strike of that leg)
# ----------------------------------------------------------------------------------------------

# Thigh angle from the vertical (deg), flexion > 0, every 5 % of the cycle: +24 deg at heel
# strike, -20 deg at the end of stance (~55 %), toe-off at ~60 %, swing forward to +25 deg.
_HIP_TABLE = np.array(
    [24, 23, 21, 17, 12, 7, 2, -3, -8, -13, -17, -20, -18, -10, 0, 10, 18, 23, 25, 25], dtype=float
)
# Knee flexion (deg): loading-response bump ~18 deg at 15 %, near straight in late stance,
# ~60 deg peak at ~70 % (mid-swing), straight again for heel strike (Winter's normative shape).
_KNEE_TABLE = np.array(
    [5, 12, 17, 18, 15, 11, 7, 5, 5, 7, 12, 22, 37, 52, 60, 58, 47, 30, 14, 6], dtype=float
)
_N_HARMONICS = 6


def _fourier(table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    coeffs = np.fft.rfft(table) / len(table)
    return coeffs[: _N_HARMONICS + 1], np.arange(_N_HARMONICS + 1)


_HIP_FOURIER = _fourier(_HIP_TABLE)
_KNEE_FOURIER = _fourier(_KNEE_TABLE)


def _eval_fourier(fc, phase) -> np.ndarray:
    coeffs, k = fc
    phase = np.asarray(phase, dtype=float)
    e = np.exp(2j * np.pi * phase[..., None] * k)
    scale = np.where(k == 0, 1.0, 2.0)
    return np.real(e * coeffs * scale).sum(-1)


def _hip_curve(phase):
    return _eval_fourier(_HIP_FOURIER, phase) * _D


def _knee_curve(phase):
    return np.maximum(_eval_fourier(_KNEE_FOURIER, phase), 0.0) * _D


_HIP_MEAN = float(np.real(_HIP_FOURIER[0][0])) * _D


# ----------------------------------------------------------------------------------------------
# Poses
# ----------------------------------------------------------------------------------------------

ANGLES = (
    "pelvis_yaw", "trunk_pitch", "trunk_roll", "trunk_yaw", "head_flex",
    "hip_flex_l", "hip_abd_l", "knee_l", "hip_flex_r", "hip_abd_r", "knee_r",
    "sh_flex_l", "sh_abd_l", "sh_rot_l", "elbow_l", "sh_flex_r", "sh_abd_r", "sh_rot_r", "elbow_r",
)  # fmt: skip

# Quiet standing, in degrees: the base of every motion.
_STAND = {
    "pelvis_yaw": 0.0, "trunk_pitch": 1.0, "trunk_roll": 0.0, "trunk_yaw": 0.0, "head_flex": 5.0,
    "hip_flex_l": 0.0, "hip_abd_l": 4.0, "knee_l": 3.0,
    "hip_flex_r": 0.0, "hip_abd_r": 4.0, "knee_r": 3.0,
    "sh_flex_l": 3.0, "sh_abd_l": 7.0, "sh_rot_l": 0.0, "elbow_l": 12.0,
    "sh_flex_r": 3.0, "sh_abd_r": 7.0, "sh_rot_r": 0.0, "elbow_r": 12.0,
}  # fmt: skip


def stand_pose(n: int) -> dict[str, np.ndarray]:
    """Quiet standing at n frames: {angle: [n] rad}, every name of :data:`ANGLES`."""
    return {k: np.full(n, v * _D) for k, v in _STAND.items()}



def _smootherstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def _walk_pose(phase: np.ndarray) -> dict[str, np.ndarray]:
    """Walking angles at cycle phase (0 = left heel strike, the right leg half a cycle later)."""
    pose = stand_pose(len(phase))
    hip_l, hip_r = _hip_curve(phase), _hip_curve(phase + 0.5)
    pose.update(
        hip_flex_l=hip_l, knee_l=_knee_curve(phase), hip_abd_l=np.full_like(phase, 2.0 * _D),
        hip_flex_r=hip_r, knee_r=_knee_curve(phase + 0.5), hip_abd_r=np.full_like(phase, 2.0 * _D),
        trunk_pitch=np.full_like(phase, 4.0 * _D),
    )  # fmt: skip
    # Arms swing opposite to the legs (~ +-13 deg about 6 deg forward); the elbow bends more as
    # the arm swings forward.
    for side, hip in (("l", hip_l), ("r", hip_r)):
        flex = 6.0 * _D - 0.6 * (hip - _HIP_MEAN)
        pose[f"sh_flex_{side}"] = flex
        pose[f"sh_abd_{side}"] = np.full_like(phase, 8.0 * _D)
        pose[f"elbow_{side}"] = 20.0 * _D + 0.4 * flex
    # The pelvis turns with the forward leg (+-5 deg), the thorax turns a little the other way.
    pose["pelvis_yaw"] = -5.0 * _D * (hip_l - hip_r) / (45.0 * _D)
    pose["trunk_yaw"] = -1.3 * pose["pelvis_yaw"]
    return pose


def _wave_pose(phase: np.ndarray, side: str, amplitude_deg: float) -> dict[str, np.ndarray]:
    """One arm raised to the side, forearm up, swinging side to side about the elbow."""
    pose = stand_pose(len(phase))
    pose[f"sh_flex_{side}"] = np.full_like(phase, 15.0 * _D)
    pose[f"sh_abd_{side}"] = np.full_like(phase, 85.0 * _D)
    pose[f"sh_rot_{side}"] = np.full_like(phase, 90.0 * _D)
    pose[f"elbow_{side}"] = 80.0 * _D + amplitude_deg * _D * np.sin(2.0 * np.pi * phase)
    # A slight lean away from the raised arm.
    pose["trunk_roll"] = np.full_like(phase, (-2.0 if side == "r" else 2.0) * _D)
    return pose


def _bow_pose(tau: np.ndarray, start: float, bow_s: float, depth_deg: float):
    """Trunk flexes to ``depth_deg`` and back over ``bow_s`` seconds from ``start``."""
    pose = stand_pose(len(tau))
    u = (tau - start) / bow_s
    ramp = 0.35
    profile = np.where(u < 0.5, _smootherstep(u / ramp), _smootherstep((1.0 - u) / ramp))
    profile = np.where((u <= 0) | (u >= 1), 0.0, profile)
    pose["trunk_pitch"] = pose["trunk_pitch"] + depth_deg * _D * profile
    pose["head_flex"] = pose["head_flex"] + 15.0 * _D * profile
    pose["sh_flex_l"] = pose["sh_flex_l"] - 5.0 * _D * profile
    pose["sh_flex_r"] = pose["sh_flex_r"] - 5.0 * _D * profile
    return pose


# ----------------------------------------------------------------------------------------------
# The packaged motions
# ----------------------------------------------------------------------------------------------


def _stand(seg, tau, phase, blend_s):
    return stand_pose(len(tau))


def _walk(seg, tau, phase, blend_s):
    return _walk_pose(phase)


def _bow(seg, tau, phase, blend_s):
    bow_s = min(seg.param("bow_s"), seg.duration - blend_s)
    if bow_s <= 0:
        raise ValueError(f"bow of {seg.duration} s leaves no time after the transition")
    return _bow_pose(tau, blend_s, bow_s, seg.param("depth_deg"))


def _wave(side: str):
    def pose(seg, tau, phase, blend_s):
        return _wave_pose(phase, side, seg.param("amplitude_deg"))

    return pose


# Default cycle periods (s): a comfortable walk (cadence ~109 steps/min) and a ~1.4 Hz wave.
MOTIONS: Registry[Motion] = Registry("demonstrator motion", (
    Motion("stand", _stand, sway_weight=1.0),
    Motion("walk", _walk, period_s=1.1, sway_weight=0.0, travels=True),
    Motion("bow", _bow, params={"depth_deg": 45.0, "bow_s": 2.5}, sway_weight=0.3),
    Motion("wave_right", _wave("r"), period_s=0.7, params={"amplitude_deg": 25.0}, sway_weight=0.5),
    Motion("wave_left", _wave("l"), period_s=0.7, params={"amplitude_deg": 25.0}, sway_weight=0.5),
))


def motion_names() -> tuple[str, ...]:
    """The registered motions' names, in registration order."""
    return MOTIONS.names()


def periodic_motions() -> frozenset[str]:
    """The names of the registered periodic motions."""
    return frozenset(m.name for m in MOTIONS if m.periodic)
