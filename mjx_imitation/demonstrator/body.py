"""The demonstrator's body: standard human proportions and the forward kinematics of its joint
angles to the 16 KINECT joints; the walking gait's stride and pelvis speed."""

from __future__ import annotations

import dataclasses
from typing import Mapping

import numpy as np

from mjx_imitation.demonstrator.motions import _walk_pose
from mjx_imitation.skeleton import JOINT_INDEX, LINKS, NUM_JOINTS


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
