"""A procedural human demonstrator: KINECT-like recordings with exact ground truth.

The paper's recordings (a person in front of a KINECT: stand, walk, bow, wave right hand, wave
left hand, and a walk whose speed changes, Fig. 9) are not available, so this module makes them:
a kinematic human of standard proportions whose 16 joints (:data:`skeleton.JOINT_NAMES`) are the
forward kinematics of a handful of joint angles, driven by procedural motions, blended smoothly
from one motion to the next, and optionally made sensor-like (Gaussian jitter, dropped frames,
KINECT camera coordinates). Every frame carries its ground truth: the motion's name, and for the
periodic motions (walk, wave) the cycle period and the phase within the cycle.

Numpy only, and deterministic given a seed.

Frames and conventions
----------------------
World (the default output): metres, z up, the floor at z = 0, origin on the floor under the
pelvis at the start. The body's own frame follows :mod:`skeleton` (x from HIP_LEFT to HIP_RIGHT,
y forward, z up); a body with heading 0 faces and walks along world +y, and a heading h (degrees)
turns it counter-clockwise about z, so it faces (-sin h, cos h, 0).

Camera (``frame="camera"``): KINECT v1 skeleton space, right-handed, metres: x to the sensor's
left, y up, z along the optical axis away from the sensor. The camera stands ``camera_distance_m``
in front of the start position (at world (0, d, camera_height_m)) looking back at it (along world
-y), pitched down by ``camera_tilt_deg``; a body at heading 0 faces the camera, as KINECT assumes.
Occlusion and the sensor's range are not modelled.

Joint angles (all in degrees in the tables below; radians inside)
-----------------------------------------------------------------
Every limb bone is a rotation of a unit vector, so bones are exactly rigid whatever the angles,
and blending two motions blends angles, never positions.

* legs: thigh = Rx(hip_flex) Ry(-s hip_abd) (0, 0, -1), shank = thigh rotation . Rx(-knee)
  (0, 0, -1), with s = -1 on the left and +1 on the right: hip flexion swings the thigh forward,
  abduction swings it outward, knee flexion swings the shank backward.
* trunk (HIP_CENTER -> SPINE -> SHOULDER_CENTER, rigid): Rz(trunk_yaw) Rx(-trunk_pitch)
  Ry(trunk_roll) on top of the pelvis yaw; trunk pitch > 0 bends forward (a bow). The head
  (SHOULDER_CENTER -> HEAD) has its own forward flexion on top of the trunk.
* arms, in the trunk frame: Rx(sh_flex) Ry(-s sh_abd) Rz(-s sh_rot) (0, 0, -1) for the upper arm
  (flexion forward, abduction outward, external rotation of the humerus), and that rotation .
  Rx(elbow) (0, 0, -1) for the forearm. With the arm abducted ~85 deg and externally rotated 90
  deg, elbow flexion moves the forearm side to side in the frontal plane: a wave.
* the pelvis height puts the lower ankle at the ankle height above the floor (so walking makes the
  pelvis rise and fall), and the pelvis moves forward at the blended walking speed.
* quiet-standing sway: the whole body turns rigidly about the point between the ankles by a small
  smooth random angle (a fraction of a degree, seeded).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from mjx_imitation.skeleton import JOINT_INDEX, JOINT_NAMES, LINKS, NUM_JOINTS

__all__ = [
    "MOTIONS",
    "PERIODIC_MOTIONS",
    "DEFAULT_PERIOD_S",
    "MOTION_PARAMS",
    "Body",
    "Segment",
    "SegmentSpan",
    "Demonstration",
    "Options",
    "demonstrate",
    "default_script",
    "speed_change_walk_script",
    "write",
    "read_labels",
    "labels_path",
    "camera_to_world",
    "walk_stride_length",
]

MOTIONS: tuple[str, ...] = ("stand", "walk", "bow", "wave_right", "wave_left")
PERIODIC_MOTIONS: frozenset[str] = frozenset({"walk", "wave_right", "wave_left"})
# Default cycle periods (s): a comfortable walk (cadence ~109 steps/min) and a ~1.4 Hz wave.
DEFAULT_PERIOD_S: dict[str, float] = {"walk": 1.1, "wave_right": 0.7, "wave_left": 0.7}
# Motion options a Segment's ``params`` may set, with their defaults.
MOTION_PARAMS: dict[str, dict[str, float]] = {
    "stand": {},
    "walk": {},
    "bow": {"depth_deg": 45.0, "bow_s": 2.5},
    "wave_right": {"amplitude_deg": 25.0},
    "wave_left": {"amplitude_deg": 25.0},
}
# How much of the quiet-standing sway each motion carries.
_SWAY_WEIGHT = {"stand": 1.0, "walk": 0.0, "bow": 0.3, "wave_right": 0.5, "wave_left": 0.5}

_D = math.pi / 180.0


# ----------------------------------------------------------------------------------------------
# Body
# ----------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Body:
    """Human proportions: every length is a ratio of the body height (Winter's anthropometry).

    The leg and arm ratios are Winter's (Biomechanics and Motor Control of Human Movement, Fig.
    4.1): hip joint 0.530 H above the floor, knee 0.285 H, ankle 0.039 H (so thigh 0.245 H and
    shank 0.246 H), shoulder (acromion) 0.818 H, upper arm 0.186 H, forearm 0.146 H, shoulder width
    0.259 H. The hip joint centres are 0.11 H apart (~19 cm at 1.70 m): Winter's hip width 0.191 H
    is the breadth across the trochanters, outside the joints that a KINECT reports. The trunk
    joints are placed like KINECT v1's: HIP_CENTER a little above the hip line, SPINE on the lower
    back, SHOULDER_CENTER at the base of the neck, HEAD at the centre of the head (0.935 H; the top
    of the head is ``head_top`` higher).
    """

    height_m: float = 1.70
    ankle_height: float = 0.039
    shank: float = 0.246
    thigh: float = 0.245
    hip_width: float = 0.11
    pelvis_up: float = 0.03  # hip line -> HIP_CENTER
    lower_trunk: float = 0.10  # HIP_CENTER -> SPINE
    upper_trunk: float = 0.17  # SPINE -> SHOULDER_CENTER
    neck_head: float = 0.105  # SHOULDER_CENTER -> HEAD (head centre)
    head_top: float = 0.065  # HEAD joint -> top of the head
    shoulder_width: float = 0.259
    shoulder_drop: float = 0.015  # SHOULDER_CENTER -> shoulder joints, downwards
    upper_arm: float = 0.186
    forearm: float = 0.146

    def __post_init__(self):
        if not (0.5 <= self.height_m <= 2.5):
            raise ValueError(f"height_m must be in [0.5, 2.5] m, got {self.height_m}")

    def length(self, name: str) -> float:
        """A length in metres: ``name`` is one of the ratio fields."""
        return getattr(self, name) * self.height_m

    @property
    def hip_height_m(self) -> float:
        """Height of the hip joints when standing straight (m)."""
        return (self.ankle_height + self.shank + self.thigh) * self.height_m

    @property
    def head_joint_height_m(self) -> float:
        """Height of the HEAD joint when standing straight (m)."""
        return (
            self.ankle_height + self.shank + self.thigh + self.pelvis_up + self.lower_trunk
            + self.upper_trunk + self.neck_head
        ) * self.height_m

    def bone_lengths(self) -> dict[tuple[str, str], float]:
        """The length (m) of every link of :data:`skeleton.LINKS`."""
        table = {
            ("HIP_CENTER", "SPINE"): "lower_trunk",
            ("SPINE", "SHOULDER_CENTER"): "upper_trunk",
            ("SHOULDER_CENTER", "HEAD"): "neck_head",
            ("SHOULDER_LEFT", "ELBOW_LEFT"): "upper_arm",
            ("ELBOW_LEFT", "WRIST_LEFT"): "forearm",
            ("SHOULDER_RIGHT", "ELBOW_RIGHT"): "upper_arm",
            ("ELBOW_RIGHT", "WRIST_RIGHT"): "forearm",
            ("HIP_LEFT", "KNEE_LEFT"): "thigh",
            ("KNEE_LEFT", "ANKLE_LEFT"): "shank",
            ("HIP_RIGHT", "KNEE_RIGHT"): "thigh",
            ("KNEE_RIGHT", "ANKLE_RIGHT"): "shank",
        }
        return {link: self.length(table[link]) for link in LINKS}


# ----------------------------------------------------------------------------------------------
# Script
# ----------------------------------------------------------------------------------------------

PeriodSpec = float | Sequence[tuple[float, float]] | Callable[[np.ndarray], np.ndarray] | None


@dataclasses.dataclass(frozen=True)
class Segment:
    """One motion of a script.

    Attributes:
      motion: one of :data:`MOTIONS`.
      duration: seconds (> 0). The blend into this motion takes the first ``transition_s`` of it.
      period: periodic motions only (walk, wave_*): the cycle period in seconds, as a number; or a
        schedule of ``(t, period)`` knots, t in seconds from the segment's start, interpolated
        linearly and held constant outside the knots (a step is two knots close together); or a
        callable mapping segment times [N] (s) to periods [N] (s). None: the motion's default
        (:data:`DEFAULT_PERIOD_S`). The phase is the integral of 1/period, so a changing period
        keeps the motion smooth and the ground truth exact.
      heading_deg: where the body faces/walks during this segment (degrees, counter-clockwise
        from world +y); None: the ``heading_deg`` given to :func:`demonstrate`.
      params: motion options, see :data:`MOTION_PARAMS` (bow: depth_deg, bow_s; wave:
        amplitude_deg).
    """

    motion: str
    duration: float
    period: PeriodSpec = None
    heading_deg: float | None = None
    params: Mapping[str, float] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if self.motion not in MOTIONS:
            raise ValueError(f"unknown motion {self.motion!r}; expected one of {MOTIONS}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"{self.motion}: duration must be > 0 s, got {self.duration}")
        if self.period is not None and self.motion not in PERIODIC_MOTIONS:
            raise ValueError(f"{self.motion} is not periodic and takes no period")
        if self.period is not None and not callable(self.period):
            if np.ndim(self.period) == 0:
                if not float(self.period) > 0:
                    raise ValueError(f"{self.motion}: period must be > 0 s, got {self.period}")
            else:
                knots = np.asarray(self.period, dtype=float)
                if knots.ndim != 2 or knots.shape[1] != 2 or len(knots) == 0:
                    raise ValueError(f"{self.motion}: period schedule must be (t, period) pairs")
                if np.any(np.diff(knots[:, 0]) < 0) or np.any(knots[:, 1] <= 0):
                    raise ValueError(
                        f"{self.motion}: schedule times must not decrease and periods must be > 0"
                    )
        unknown = set(self.params) - set(MOTION_PARAMS[self.motion])
        if unknown:
            raise ValueError(f"{self.motion}: unknown params {sorted(unknown)}")

    @property
    def periodic(self) -> bool:
        return self.motion in PERIODIC_MOTIONS

    def param(self, name: str) -> float:
        return float(self.params.get(name, MOTION_PARAMS[self.motion][name]))

    def period_at(self, tau) -> np.ndarray:
        """Cycle period (s) at segment times ``tau`` (s); NaN for a non-periodic motion."""
        tau = np.asarray(tau, dtype=float)
        if not self.periodic:
            return np.full(tau.shape, np.nan)
        spec = self.period if self.period is not None else DEFAULT_PERIOD_S[self.motion]
        if callable(spec):
            out = np.broadcast_to(np.asarray(spec(tau), dtype=float), tau.shape).copy()
            if np.any(~(out > 0)):
                raise ValueError(f"{self.motion}: period callable returned a non-positive period")
            return out
        if np.ndim(spec) == 0:
            return np.full(tau.shape, float(spec))
        knots = np.asarray(spec, dtype=float)
        return np.interp(tau, knots[:, 0], knots[:, 1])

    def to_json(self) -> dict[str, Any]:
        if callable(self.period):
            period: Any = "callable"
        elif self.period is None or np.ndim(self.period) == 0:
            period = None if self.period is None else float(self.period)
        else:
            period = [[float(a), float(b)] for a, b in self.period]
        return {
            "motion": self.motion,
            "duration": float(self.duration),
            "period": period,
            "heading_deg": self.heading_deg,
            "params": {k: float(v) for k, v in self.params.items()},
        }


@dataclasses.dataclass(frozen=True)
class SegmentSpan:
    """Where a segment of the script landed: [start, end) in seconds, and its frames [i0, i1)."""

    motion: str
    start: float
    end: float
    first_frame: int
    end_frame: int
    segment: Segment


def default_script() -> list[Segment]:
    """stand -> wave_right -> walk (10 s) -> bow -> wave_left -> stand (27.5 s in all)."""
    return [
        Segment("stand", 3.0),
        Segment("wave_right", 4.0, period=0.7),
        Segment("walk", 10.0, period=1.1),
        Segment("bow", 3.5),
        Segment("wave_left", 4.0, period=0.6),
        Segment("stand", 3.0),
    ]


def speed_change_walk_script(
    periods: Sequence[float] = (0.8, 1.0, 1.3),
    step_s: float = 10.0,
    ramp_s: float = 1.0,
) -> list[Segment]:
    """A walk whose speed changes every ``step_s`` (paper Fig. 9 style; 30 s by default).

    One walk segment whose cycle period starts at ``periods[0]`` (fast) and changes to each next
    value at every multiple of ``step_s``, over a linear ramp of ``ramp_s`` centred on the change.
    Pass increasing periods to slow down (the default) or decreasing ones to speed up. The stride
    length stays the same, so the walking speed is stride / period.
    """
    periods = [float(p) for p in periods]
    if not periods or min(periods) <= 0:
        raise ValueError("periods must be positive")
    if not (step_s > 0 and 0 <= ramp_s < step_s):
        raise ValueError("need step_s > 0 and 0 <= ramp_s < step_s")
    knots = [(0.0, periods[0])]
    for k in range(1, len(periods)):
        t = k * step_s
        knots.append((t - 0.5 * ramp_s, periods[k - 1]))
        knots.append((t + 0.5 * ramp_s, periods[k]))
    return [Segment("walk", step_s * len(periods), period=tuple(knots))]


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

_ANGLES = (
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


def _stand_pose(n: int) -> dict[str, np.ndarray]:
    return {k: np.full(n, v * _D) for k, v in _STAND.items()}


def _smootherstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def _walk_pose(phase: np.ndarray) -> dict[str, np.ndarray]:
    """Walking angles at cycle phase (0 = left heel strike, the right leg half a cycle later)."""
    pose = _stand_pose(len(phase))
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
    pose = _stand_pose(len(phase))
    pose[f"sh_flex_{side}"] = np.full_like(phase, 15.0 * _D)
    pose[f"sh_abd_{side}"] = np.full_like(phase, 85.0 * _D)
    pose[f"sh_rot_{side}"] = np.full_like(phase, 90.0 * _D)
    pose[f"elbow_{side}"] = 80.0 * _D + amplitude_deg * _D * np.sin(2.0 * np.pi * phase)
    # A slight lean away from the raised arm.
    pose["trunk_roll"] = np.full_like(phase, (-2.0 if side == "r" else 2.0) * _D)
    return pose


def _bow_pose(tau: np.ndarray, start: float, bow_s: float, depth_deg: float):
    """Trunk flexes to ``depth_deg`` and back over ``bow_s`` seconds from ``start``."""
    pose = _stand_pose(len(tau))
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
# Forward kinematics
# ----------------------------------------------------------------------------------------------


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([o, z, z, z, c, -s, z, s, c], -1).reshape(a.shape + (3, 3))


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([c, z, s, z, o, z, -s, z, c], -1).reshape(a.shape + (3, 3))


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([c, -s, z, s, c, z, z, z, o], -1).reshape(a.shape + (3, 3))


def _mm(*mats):
    out = mats[0]
    for m in mats[1:]:
        out = np.einsum("...ij,...jk->...ik", out, m)
    return out


def _mv(m, v):
    return np.einsum("...ij,...j->...i", m, v)


_DOWN = np.array([0.0, 0.0, -1.0])
_UP = np.array([0.0, 0.0, 1.0])


def _forward_kinematics(
    pose: Mapping[str, np.ndarray],
    body: Body,
    pelvis_xy: np.ndarray,
    heading: np.ndarray,
    sway: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions [N, 16, 3] (world, z up) of a pose, and the hip midpoint [N, 3] before sway.

    Heading and sway angles in radians.
    """
    n = len(heading)
    L = body.length
    joints = np.zeros((n, NUM_JOINTS, 3))
    j = JOINT_INDEX

    def put(name, value):
        joints[:, j[name]] = value

    # Legs, in the pelvis frame (yaw only); the lower ankle sets the pelvis height.
    legs = {}
    for side, s in (("l", -1.0), ("r", 1.0)):
        r_hip = _mm(_rx(pose[f"hip_flex_{side}"]), _ry(-s * pose[f"hip_abd_{side}"]))
        thigh = _mv(r_hip, _DOWN) * L("thigh")
        shank = _mv(_mm(r_hip, _rx(-pose[f"knee_{side}"])), _DOWN) * L("shank")
        legs[side] = (s, thigh, shank)
    extent = np.maximum(*(-(th[:, 2] + sh[:, 2]) for _, th, sh in legs.values()))
    pelvis = np.column_stack([pelvis_xy, L("ankle_height") + extent])

    r_pelvis = _rz(heading + pose["pelvis_yaw"])
    for side, (s, thigh, shank) in legs.items():
        suffix = "LEFT" if side == "l" else "RIGHT"
        hip = pelvis + _mv(r_pelvis, np.array([s * 0.5 * L("hip_width"), 0.0, 0.0]))
        knee = hip + _mv(r_pelvis, thigh)
        put(f"HIP_{suffix}", hip)
        put(f"KNEE_{suffix}", knee)
        put(f"ANKLE_{suffix}", knee + _mv(r_pelvis, shank))

    # Trunk and head.
    hip_center = pelvis + _mv(r_pelvis, _UP * L("pelvis_up"))
    r_trunk = _mm(
        r_pelvis, _rz(pose["trunk_yaw"]), _rx(-pose["trunk_pitch"]), _ry(pose["trunk_roll"])
    )
    spine = hip_center + _mv(r_trunk, _UP * L("lower_trunk"))
    shoulder_center = spine + _mv(r_trunk, _UP * L("upper_trunk"))
    head = shoulder_center + _mv(_mm(r_trunk, _rx(-pose["head_flex"])), _UP * L("neck_head"))
    put("HIP_CENTER", hip_center)
    put("SPINE", spine)
    put("SHOULDER_CENTER", shoulder_center)
    put("HEAD", head)

    # Arms, in the trunk frame.
    for side, s in (("l", -1.0), ("r", 1.0)):
        suffix = "LEFT" if side == "l" else "RIGHT"
        shoulder = shoulder_center + _mv(
            r_trunk, np.array([s * 0.5 * L("shoulder_width"), 0.0, -L("shoulder_drop")])
        )
        r_arm = _mm(
            r_trunk,
            _rx(pose[f"sh_flex_{side}"]),
            _ry(-s * pose[f"sh_abd_{side}"]),
            _rz(-s * pose[f"sh_rot_{side}"]),
        )
        elbow = shoulder + _mv(r_arm, _DOWN * L("upper_arm"))
        wrist = elbow + _mv(_mm(r_arm, _rx(pose[f"elbow_{side}"])), _DOWN * L("forearm"))
        put(f"SHOULDER_{suffix}", shoulder)
        put(f"ELBOW_{suffix}", elbow)
        put(f"WRIST_{suffix}", wrist)

    if sway is not None:
        # Rigid rotation of the whole body about the point between the ankles: ap (forward,
        # about the body's x axis) and ml (sideways, about its y axis).
        pivot = 0.5 * (joints[:, j["ANKLE_LEFT"]] + joints[:, j["ANKLE_RIGHT"]])
        r_h = _rz(heading)
        r_sway = _mm(r_h, _rx(-sway[:, 0]), _ry(sway[:, 1]), np.swapaxes(r_h, -1, -2))
        joints = pivot[:, None] + np.einsum("nij,nkj->nki", r_sway, joints - pivot[:, None])
    return joints, pelvis


def _gait_profile(body: Body, samples: int = 400) -> tuple[float, np.ndarray]:
    """Stride length (m) and the pelvis speed profile over a cycle (mean 1, [samples]).

    A few ms: :func:`demonstrate` computes it once per call, for its body.

    The foot in contact (the lower ankle) moves back relative to the pelvis over stance; the
    pelvis advances by exactly that much over a cycle (the stride). Its speed follows the contact
    foot's backward speed smoothed over ~3 % of the cycle (sigma), so the pelvis speeds up and
    slows down within a cycle (0.73-1.29 of the mean) and the contact foot barely slides (~6 % of
    the distance walked, all around the hand-over from one foot to the other).
    """
    phase = np.arange(samples + 1) / samples
    pose = _walk_pose(phase)
    joints, _ = _forward_kinematics(pose, body, np.zeros((len(phase), 2)), np.zeros(len(phase)))
    ankles = joints[:, [JOINT_INDEX["ANKLE_LEFT"], JOINT_INDEX["ANKLE_RIGHT"]]]
    contact = np.argmin(ankles[:-1, :, 2], axis=1)
    idx = np.arange(samples)
    back = -(ankles[idx + 1, contact, 1] - ankles[idx, contact, 1])
    stride = float(back.sum())
    lag = np.minimum(idx, samples - idx) / samples
    kernel = np.exp(-0.5 * (lag / 0.03) ** 2)
    kernel /= kernel.sum()
    profile = np.real(np.fft.ifft(np.fft.fft(back / back.mean()) * np.fft.fft(kernel)))
    return stride, profile


def walk_stride_length(body: Body | None = None) -> float:
    """Stride length (m) of the procedural gait: how far the stance foot moves back over a cycle.

    The pelvis advances by this much per cycle, so the walking speed is stride / period (about
    1.26 m, so 1.15 m/s at a 1.1 s period, for a 1.70 m body).
    """
    return _gait_profile(body or Body())[0]


def _pelvis_speed_factor(profile: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """The within-cycle pelvis speed / mean speed at cycle phases (periodic interpolation of
    ``profile``, the second output of :func:`_gait_profile`)."""
    m = len(profile)
    x = np.mod(phase, 1.0) * m  # profile[i] is the speed over [i, i + 1) / m
    i0 = np.floor(x - 0.5).astype(int)
    f = x - 0.5 - i0
    return (1.0 - f) * profile[i0 % m] + f * profile[(i0 + 1) % m]


# ----------------------------------------------------------------------------------------------
# Demonstration
# ----------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Demonstration:
    """A generated recording and its ground truth.

    Attributes:
      time: [T] seconds from 0 at ``rate_hz``.
      joints: [T, 16, 3] metres, JOINT_NAMES order; z-up world (``frame == "world"``) or KINECT
        camera coordinates (``frame == "camera"``, y up); jitter added; dropped frames are zeros.
      joints_true: [T, 16, 3] the same without jitter and dropouts.
      label: [T] str, the motion of the segment each frame belongs to (a transition frame
        belongs to the motion it enters), or ``transition_label`` on transition frames if that
        was given.
      period: [T] cycle period (s) of the labelled motion; NaN when it is not periodic.
      phase: [T] phase in [0, 1) of the labelled motion's cycle; NaN when it is not periodic.
        Walk: 0 = left heel strike (left thigh furthest forward); wave: 0 = the forearm upright-ish
        (elbow at its mean angle) and moving towards the head.
      transition: [T] bool, frames within a blend from the previous motion.
      valid: [T] bool, False on dropped (all-zero) frames.
      speed: [T] ground-truth walking speed, stride / period (m/s; 0 when not walking, blended
        in transitions). The pelvis itself speeds up and slows down around it within a cycle.
      pelvis: [T, 3] ground-truth hip midpoint (world, z up, m), before sway.
      heading_deg: [T] ground-truth facing direction (deg, counter-clockwise from world +y).
      segments: where each Segment of the script landed.
    """

    time: np.ndarray
    joints: np.ndarray
    joints_true: np.ndarray
    label: np.ndarray
    period: np.ndarray
    phase: np.ndarray
    transition: np.ndarray
    valid: np.ndarray
    speed: np.ndarray
    pelvis: np.ndarray
    heading_deg: np.ndarray
    segments: tuple[SegmentSpan, ...]
    rate_hz: float
    seed: int
    noise_m: float
    body: Body
    frame: str
    stride_length_m: float
    camera_rotation: np.ndarray
    camera_position: np.ndarray

    @property
    def up(self) -> str | tuple[float, float, float]:
        """The vertical of ``joints``: "z" (world), "y" (level camera) or the world's up as a
        3-vector in camera coordinates (tilted camera), as the mocap readers' ``up_axis`` takes."""
        if self.frame == "world":
            return "z"
        v = self.camera_rotation[:, 2]
        if np.allclose(v, [0.0, 1.0, 0.0], atol=1e-12):
            return "y"
        return (float(v[0]), float(v[1]), float(v[2]))

    @property
    def height_m(self) -> float:
        return self.body.height_m

    def __len__(self) -> int:
        return len(self.time)


def camera_to_world(joints_cam, rotation, position) -> np.ndarray:
    """KINECT camera coordinates [..., 3] -> world (z up) with the camera's pose.

    ``rotation`` has the camera's x, y, z axes (in world coordinates) as rows, ``position`` is the
    camera centre in the world, so p_cam = rotation @ (p_world - position).
    """
    return np.einsum("...i,ij->...j", np.asarray(joints_cam), rotation) + position


def _camera_pose(distance_m: float, height_m: float, tilt_deg: float):
    t = tilt_deg * _D
    forward = np.array([0.0, -math.cos(t), -math.sin(t)])  # optical axis, towards the subject
    up = np.array([0.0, -math.sin(t), math.cos(t)])
    left = np.cross(up, forward)  # the sensor's left, x = y cross z
    return np.stack([left, up, forward]), np.array([0.0, distance_m, height_m])


def _sway_signal(rng: np.random.Generator, time: np.ndarray, rms_deg: float) -> np.ndarray:
    """A smooth random angle (rad): three sinusoids between 0.1 and 0.6 Hz with the given rms."""
    freqs = rng.uniform(0.1, 0.6, size=3)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=3)
    amps = rng.uniform(0.5, 1.0, size=3)
    amps *= rms_deg * _D / math.sqrt(0.5 * np.sum(amps**2))
    return np.sum(amps * np.sin(2.0 * np.pi * freqs * time[:, None] + phases), axis=1)


@dataclasses.dataclass(frozen=True)
class Options:
    """How :func:`demonstrate` performs and records a script (every keyword it takes but ``seed``).

    Performer:
      height_m: body height (m); the segment lengths follow :class:`Body`.
      body: proportions; None: ``Body(height_m)``.
      heading_deg: facing/walking direction (deg, counter-clockwise from world +y) for segments
        that do not set their own.
      start_xy: pelvis position on the floor at t = 0 (world, m).
      transition_s: length of the blend between consecutive motions (s).
      sway_deg: rms of the quiet-standing sway angle, forward and sideways (deg); 0: none.
    Sensor:
      rate_hz: frame rate (KINECT v1: 30 Hz).
      noise_m: std of the Gaussian jitter added to every coordinate of every joint (m); 0: none.
      dropout_prob: probability that a frame starts a dropout (all-zero rows, as when KINECT
        loses the skeleton); 0: none.
      dropout_burst: dropouts last 1..dropout_burst frames (uniform).
      frame: "world" (z up) or "camera" (KINECT camera coordinates, y up).
      camera_distance_m, camera_height_m, camera_tilt_deg: the camera's pose (see module doc).
    Ground truth:
      transition_label: None labels transition frames with the motion they enter; a string
        (e.g. "transition") labels them with that string instead (period and phase stay those of
        the entered motion).
    """

    rate_hz: float = 30.0
    noise_m: float = 0.01
    height_m: float = 1.70
    heading_deg: float = 0.0
    transition_s: float = 0.5
    transition_label: str | None = None
    sway_deg: float = 0.5
    dropout_prob: float = 0.0
    dropout_burst: int = 1
    frame: str = "world"
    camera_distance_m: float = 3.5
    camera_height_m: float = 0.8
    camera_tilt_deg: float = 0.0
    start_xy: tuple[float, float] = (0.0, 0.0)
    body: Body | None = None

    def __post_init__(self):
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")
        if self.noise_m < 0 or self.sway_deg < 0 or self.transition_s < 0:
            raise ValueError("noise_m, sway_deg and transition_s must be >= 0")
        if not 0.0 <= self.dropout_prob < 1.0 or self.dropout_burst < 1:
            raise ValueError("need 0 <= dropout_prob < 1 and dropout_burst >= 1")
        if self.frame not in ("world", "camera"):
            raise ValueError(f"frame must be 'world' or 'camera', got {self.frame!r}")

    @property
    def performer(self) -> Body:
        """The body that performs: ``body``, else ``Body(height_m)``."""
        return self.body or Body(height_m=self.height_m)


def demonstrate(
    script: Sequence[Segment], *, seed: int = 0, options: Options | None = None, **overrides
) -> Demonstration:
    """Generate a recording of ``script`` with its per-frame ground truth.

    Args:
      script: the motions in order; each one blends in over its first ``transition_s``.
      seed: seeds np.random.default_rng; the same seed gives the same output.
      options: how the script is performed and recorded (:class:`Options`; default ``Options()``).
      **overrides: :class:`Options` fields that replace those of ``options``, e.g.
        ``demonstrate(script, seed=3, noise_m=0.0, frame="camera")``.
    Returns:
      a :class:`Demonstration`.
    """
    script = list(script)
    if not script:
        raise ValueError("script is empty")
    if not all(isinstance(s, Segment) for s in script):
        raise TypeError("script must be a sequence of Segment")
    opts = Options(**overrides) if options is None else dataclasses.replace(options, **overrides)
    body = opts.performer
    stride, gait = _gait_profile(body)

    sway_rng, noise_rng, drop_rng = np.random.default_rng(seed).spawn(3)
    clock = _Timeline.of(script, opts.rate_hz, opts.transition_s)
    phases, periods = _cycle_phases(script, clock)
    heading = _heading(script, clock.weights, opts.heading_deg)
    motion = _perform(script, clock, phases, periods, stride, gait)

    pelvis_xy = _pelvis_path(motion.pelvis_speed, heading, opts.start_xy, opts.rate_hz)
    sway = _sway(sway_rng, clock.time, opts.sway_deg, motion.sway_weight)
    world, pelvis_gt = _forward_kinematics(
        motion.pose, body, pelvis_xy, heading, sway if opts.sway_deg > 0 else None
    )
    cam_r, cam_p = _camera_pose(opts.camera_distance_m, opts.camera_height_m, opts.camera_tilt_deg)
    true = world if opts.frame == "world" else np.einsum("ij,ntj->nti", cam_r, world - cam_p)
    joints, valid = _sense(true, noise_rng, drop_rng, opts)
    label, period, phase, transition = _ground_truth(
        script, clock, phases, periods, opts.transition_label
    )

    return Demonstration(
        time=clock.time, joints=joints, joints_true=true, label=label, period=period, phase=phase,
        transition=transition, valid=valid, speed=motion.speed, pelvis=pelvis_gt,
        heading_deg=heading / _D, segments=clock.spans(script), rate_hz=float(opts.rate_hz),
        seed=int(seed), noise_m=float(opts.noise_m), body=body, frame=opts.frame,
        stride_length_m=stride, camera_rotation=cam_r, camera_position=cam_p,
    )  # fmt: skip


@dataclasses.dataclass(frozen=True)
class _Timeline:
    """Where the K segments of a script fall on the N frames, and how they blend.

    Attributes:
      time: [N] frame times (s), ``arange(N) / rate_hz``.
      rate_hz: the frame rate (Hz).
      starts: [K + 1] segment start times (s); the last entry is the script's total duration.
      first, end: [K] int, the frames [first, end) that belong to each segment.
      blends: [K] length (s) of each segment's blend-in (0 for the first segment).
      weights: [K, N] each segment's blend weight at each frame (each column sums to 1).
    """

    time: np.ndarray
    rate_hz: float
    starts: np.ndarray
    first: np.ndarray
    end: np.ndarray
    blends: list[float]
    weights: np.ndarray

    @classmethod
    def of(cls, script: Sequence[Segment], rate_hz: float, transition_s: float) -> "_Timeline":
        """The frames of ``script`` at ``rate_hz`` (Hz), each segment blending in over its first
        ``transition_s`` (s; the whole segment if shorter) with a smootherstep."""
        starts = np.concatenate([[0.0], np.cumsum([s.duration for s in script])])
        total = float(starts[-1])
        n = int(round(total * rate_hz))
        if n < 2:
            raise ValueError(f"script of {total} s at {rate_hz} Hz gives fewer than two frames")
        time = np.arange(n) / rate_hz
        first = np.searchsorted(time, starts[:-1] - 1e-9)
        end = np.append(first[1:], n)
        # Blend weights: segment k rises over its first blend_k seconds and hands over to k + 1.
        blends = [0.0] + [min(transition_s, s.duration) for s in script[1:]]
        rise = np.ones((len(script) + 1, n))
        rise[-1] = 0.0
        for k in range(1, len(script)):
            rise[k] = (
                _smootherstep((time - starts[k]) / blends[k]) if blends[k] > 0
                else (time >= starts[k]).astype(float)
            )  # fmt: skip
        return cls(time, rate_hz, starts, first, end, blends, rise[:-1] - rise[1:])

    def spans(self, script: Sequence[Segment]) -> tuple[SegmentSpan, ...]:
        """Where each segment landed (seconds and frames)."""
        s0, f0, f1 = self.starts, self.first, self.end
        return tuple(
            SegmentSpan(s.motion, float(s0[k]), float(s0[k + 1]), int(f0[k]), int(f1[k]), s)
            for k, s in enumerate(script)
        )


def _cycle_phases(script: Sequence[Segment], clock: _Timeline) -> tuple[list, list]:
    """Each periodic segment's cycle phase and period at every frame.

    The phase is the integral of 1/period from the segment's start (cycles, unwrapped; negative
    before the start, extrapolated at the first period), continued from the previous segment when
    that one is the same motion; it is integrated on a grid 8x finer than the frames for accuracy.

    Returns:
      (phases, periods): K-lists, each entry [N] (phase in cycles; period in s) for a periodic
      segment and None for the others.
    """
    time, starts, rate_hz = clock.time, clock.starts, clock.rate_hz
    n = len(time)
    sub = 8
    fine = np.arange((n - 1) * sub + 1) / (rate_hz * sub) if n > 1 else np.zeros(1)
    phases, periods = [], []
    prev_fine = None  # the previous segment's phase on the fine grid, if periodic
    for k, seg in enumerate(script):
        if not seg.periodic:
            phases.append(None)
            periods.append(None)
            prev_fine = None
            continue
        tau_f = np.maximum(fine - starts[k], 0.0)
        freq = 1.0 / seg.period_at(tau_f)
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (freq[1:] + freq[:-1]) * np.diff(fine))])
        ph = cum - np.interp(starts[k], fine, cum)
        ph = ph + np.minimum(fine - starts[k], 0.0) * freq[0]  # before the start: extrapolate
        if k > 0 and script[k - 1].motion == seg.motion and prev_fine is not None:
            ph = ph + np.interp(starts[k], fine, prev_fine)
        prev_fine = ph
        phases.append(ph[::sub])
        periods.append(seg.period_at(np.maximum(time - starts[k], 0.0)))
    return phases, periods


def _heading(script: Sequence[Segment], weights: np.ndarray, heading_deg: float) -> np.ndarray:
    """[N] facing direction (rad): the segments' headings (``heading_deg`` where a segment sets
    none) blended by ``weights`` [K, N], each unwrapped from the previous so blends turn the
    short way."""
    head = []
    for seg in script:
        h = heading_deg if seg.heading_deg is None else float(seg.heading_deg)
        if head:
            h = head[-1] + ((h - head[-1] + 180.0) % 360.0) - 180.0
        head.append(h)
    return np.einsum("kn,k->n", weights, np.asarray(head)) * _D


@dataclasses.dataclass(frozen=True)
class _Performance:
    """The blended motion of a script, frame by frame (N frames).

    Attributes:
      pose: every angle of :data:`_ANGLES` (rad), [N] each.
      speed: [N] mean walking speed (m/s; ground truth), stride / period blended.
      pelvis_speed: [N] instantaneous pelvis speed (m/s), with the within-cycle fluctuation.
      sway_weight: [N] how much of the quiet-standing sway the blended motion carries (0..1).
    """

    pose: dict[str, np.ndarray]
    speed: np.ndarray
    pelvis_speed: np.ndarray
    sway_weight: np.ndarray


def _segment_pose(seg: Segment, tau: np.ndarray, phase, blend_s: float) -> dict[str, np.ndarray]:
    """A segment's own angles (rad, [M] each) at the M frames where it is active.

    ``tau``: [M] segment times (s); ``phase``: [M] cycle phase of a periodic segment (None
    otherwise); ``blend_s``: the segment's blend-in (a bow starts after it).
    """
    if seg.motion == "stand":
        return _stand_pose(len(tau))
    if seg.motion == "walk":
        return _walk_pose(phase)
    if seg.motion == "bow":
        bow_s = min(seg.param("bow_s"), seg.duration - blend_s)
        if bow_s <= 0:
            raise ValueError(f"bow of {seg.duration} s leaves no time after the transition")
        return _bow_pose(tau, blend_s, bow_s, seg.param("depth_deg"))
    side = "r" if seg.motion == "wave_right" else "l"
    return _wave_pose(phase, side, seg.param("amplitude_deg"))


def _perform(script: Sequence[Segment], clock: _Timeline, phases: list, periods: list,
             stride: float, gait: np.ndarray) -> _Performance:
    """Blend the angles, walking speeds and sway weights of every segment by ``clock.weights``.

    ``phases`` / ``periods``: from :func:`_cycle_phases`; ``stride`` (m) and ``gait`` (the
    pelvis speed profile over a cycle, mean 1): from :func:`_gait_profile` of the body.
    """
    time, n = clock.time, len(clock.time)
    pose = {name: np.zeros(n) for name in _ANGLES}
    speed = np.zeros(n)
    pelvis_speed = np.zeros(n)
    sway_w = np.zeros(n)
    for k, seg in enumerate(script):
        w = clock.weights[k]
        active = w > 0
        if not np.any(active):
            continue
        ph = phases[k][active] if seg.periodic else None
        p = _segment_pose(seg, time[active] - clock.starts[k], ph, clock.blends[k])
        if seg.motion == "walk":
            mean_speed = stride / periods[k][active]
            speed[active] += w[active] * mean_speed
            pelvis_speed[active] += w[active] * mean_speed * _pelvis_speed_factor(gait, ph)
        for name in _ANGLES:
            pose[name][active] += w[active] * p[name]
        sway_w[active] += w[active] * _SWAY_WEIGHT[seg.motion]
    return _Performance(pose, speed, pelvis_speed, sway_w)


def _pelvis_path(pelvis_speed: np.ndarray, heading: np.ndarray, start_xy,
                 rate_hz: float) -> np.ndarray:
    """[N, 2] pelvis position on the floor plan (world, m): the speed [N] (m/s) integrated along
    the heading [N] (rad) from ``start_xy`` (trapezoid rule at ``rate_hz``)."""
    n = len(heading)
    direction = np.column_stack([-np.sin(heading), np.cos(heading)])
    vel = pelvis_speed[:, None] * direction
    return np.asarray(start_xy, dtype=float) + np.concatenate(
        [np.zeros((1, 2)), np.cumsum(0.5 * (vel[1:] + vel[:-1]) / rate_hz, axis=0)]
    )[:n]


def _sway(rng: np.random.Generator, time: np.ndarray, sway_deg: float,
          weight: np.ndarray) -> np.ndarray:
    """[N, 2] sway angles (rad), forward (rms ``sway_deg``) and sideways (0.6 of it), scaled by
    the motion's sway weight [N]. Draws from ``rng`` even when ``sway_deg`` is 0."""
    return np.column_stack(
        [_sway_signal(rng, time, sway_deg), _sway_signal(rng, time, 0.6 * sway_deg)]
    ) * weight[:, None]


def _sense(true: np.ndarray, noise_rng: np.random.Generator, drop_rng: np.random.Generator,
           opts: Options) -> tuple[np.ndarray, np.ndarray]:
    """What the sensor reports of the true joints [N, 16, 3] (m): Gaussian jitter of std
    ``opts.noise_m`` and all-zero dropped frames. Returns (joints [N, 16, 3], valid [N] bool)."""
    n = len(true)
    joints = true.copy()
    if opts.noise_m > 0:
        joints += noise_rng.normal(0.0, opts.noise_m, size=joints.shape)
    valid = np.ones(n, dtype=bool)
    if opts.dropout_prob > 0:
        starts_drop = np.flatnonzero(drop_rng.random(n) < opts.dropout_prob)
        lengths = drop_rng.integers(1, opts.dropout_burst + 1, size=len(starts_drop))
        for i0, m in zip(starts_drop, lengths):
            valid[i0 : i0 + m] = False
        joints[~valid] = 0.0
    return joints, valid


def _ground_truth(script: Sequence[Segment], clock: _Timeline, phases: list, periods: list,
                  transition_label: str | None):
    """Per-frame ground truth from the segment each frame belongs to.

    Returns (label [N] str, period [N] s (NaN: not periodic), phase [N] in [0, 1) (NaN: not
    periodic), transition [N] bool: within the blend from the previous segment).
    """
    time, n = clock.time, len(clock.time)
    seg_of = np.repeat(np.arange(len(script)), clock.end - clock.first)
    label = np.array([script[k].motion for k in seg_of], dtype=str)
    tau_of = time - clock.starts[seg_of]
    transition = (seg_of > 0) & (tau_of < np.asarray(clock.blends)[seg_of] - 1e-9)
    if transition_label is not None:
        label = label.astype(object)
        label[transition] = transition_label
        label = label.astype(str)
    period = np.full(n, np.nan)
    phase = np.full(n, np.nan)
    for k, seg in enumerate(script):
        mask = seg_of == k
        if seg.periodic:
            period[mask] = periods[k][mask]
            phase[mask] = np.mod(phases[k][mask], 1.0)
    phase = np.where(phase >= 1.0, 0.0, phase)
    return label, period, phase, transition


# ----------------------------------------------------------------------------------------------
# Files
# ----------------------------------------------------------------------------------------------


def labels_path(path) -> Path:
    """The ground-truth sidecar of a recording: ``<stem>.labels.json`` next to it."""
    path = Path(path)
    return path.with_name(f"{path.stem}.labels.json")


def _write_native(path: Path, time: np.ndarray, joints: np.ndarray, up) -> None:
    from mjx_imitation.mocap import write_native  # the project's native format writer

    if not isinstance(up, str):
        raise ValueError(
            "the native format records the up axis by name: write a frame='world' demonstration "
            "or one from a level camera (camera_tilt_deg=0)"
        )
    write_native(path, time, joints, up=up)


def _nan_to_none(values) -> list:
    return [None if not np.isfinite(v) else float(v) for v in values]


def write(path, demonstration: Demonstration) -> tuple[Path, Path]:
    """Write a demonstration in the native format and its ground truth next to it.

    Uses :func:`mjx_imitation.mocap.write_native`: ``path`` ending in .npz gives arrays ``time``,
    ``joints`` (and ``up``), .csv the native CSV (header ``time,HIP_CENTER_x,...``, a ``# up:``
    comment: "z" for the world frame, "y" for a level camera). Dropped frames are written as
    all-zero rows, which the reader treats as untracked and drops. The sidecar
    ``<stem>.labels.json`` holds the per-frame ground truth (time, label, period, phase,
    transition, valid, speed; NaN as null) and the segments (motion, start, end, ...).

    Returns:
      (recording path, labels path).
    """
    path = Path(path)
    demo = demonstration
    _write_native(path, demo.time, demo.joints, up=demo.up)
    sidecar = labels_path(path)
    doc = {
        "recording": path.name,
        "rate_hz": demo.rate_hz,
        "seed": demo.seed,
        "noise_m": demo.noise_m,
        "height_m": demo.height_m,
        "frame": demo.frame,
        "up": demo.up,
        "stride_length_m": demo.stride_length_m,
        "joint_names": list(JOINT_NAMES),
        "segments": [
            {
                "motion": s.motion,
                "start": s.start,
                "end": s.end,
                "first_frame": s.first_frame,
                "end_frame": s.end_frame,
                "spec": s.segment.to_json(),
            }
            for s in demo.segments
        ],
        "frames": {
            "time": [float(t) for t in demo.time],
            "label": [str(x) for x in demo.label],
            "period": _nan_to_none(demo.period),
            "phase": _nan_to_none(demo.phase),
            "transition": [bool(x) for x in demo.transition],
            "valid": [bool(x) for x in demo.valid],
            "speed": [float(x) for x in demo.speed],
        },
    }
    with open(sidecar, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    return path, sidecar


def read_labels(path) -> dict[str, Any]:
    """Read a ``.labels.json`` sidecar (or the sidecar of a recording path).

    Returns the JSON document with ``frames`` turned into numpy arrays (null -> NaN).
    """
    path = Path(path)
    if not path.name.endswith(".labels.json"):
        path = labels_path(path)
    with open(path) as f:
        doc = json.load(f)
    frames = doc["frames"]
    for key in ("time", "period", "phase", "speed"):
        frames[key] = np.array([np.nan if v is None else v for v in frames[key]], dtype=float)
    frames["label"] = np.array(frames["label"], dtype=str)
    for key in ("transition", "valid"):
        frames[key] = np.array(frames[key], dtype=bool)
    return doc
