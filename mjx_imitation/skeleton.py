"""The 16 captured joints, the 11-link table and link postures (paper Sec. 3.1, Eq. 1).

One table for the human and the robot: human recordings give the 16 joints from a motion capture
and the robot model has 16 MuJoCo sites with the same names, so both sides go through
:func:`link_postures` and are only ever compared as link postures, never as joint angles.

The robot frame (paper Fig. 4): origin at the centre of HIP_LEFT and HIP_RIGHT, z vertical up,
x from HIP_LEFT to HIP_RIGHT with its z part removed, y = z x x (so y points forward for a person
or robot standing upright).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

# Kinect v1 joint names, minus the hands and feet (Kinect v1 has 20; the paper uses 16).
JOINT_NAMES: tuple[str, ...] = (
    "HIP_CENTER",
    "SPINE",
    "SHOULDER_CENTER",
    "HEAD",
    "SHOULDER_LEFT",
    "ELBOW_LEFT",
    "WRIST_LEFT",
    "SHOULDER_RIGHT",
    "ELBOW_RIGHT",
    "WRIST_RIGHT",
    "HIP_LEFT",
    "KNEE_LEFT",
    "ANKLE_LEFT",
    "HIP_RIGHT",
    "KNEE_RIGHT",
    "ANKLE_RIGHT",
)
NUM_JOINTS = len(JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}

# The 11 links of adjacent joints (paper Fig. 3, whose picture is not in the text; this is the
# natural reading of "16 joints, 11 links of adjacent joints": the spine chain, and two links for
# every limb). The shoulder girdle and the pelvis are not links: their directions are fixed by the
# frame (x is the hip line) or carry no motion of the repertoire.
LINKS: tuple[tuple[str, str], ...] = (
    ("HIP_CENTER", "SPINE"),
    ("SPINE", "SHOULDER_CENTER"),
    ("SHOULDER_CENTER", "HEAD"),
    ("SHOULDER_LEFT", "ELBOW_LEFT"),
    ("ELBOW_LEFT", "WRIST_LEFT"),
    ("SHOULDER_RIGHT", "ELBOW_RIGHT"),
    ("ELBOW_RIGHT", "WRIST_RIGHT"),
    ("HIP_LEFT", "KNEE_LEFT"),
    ("KNEE_LEFT", "ANKLE_LEFT"),
    ("HIP_RIGHT", "KNEE_RIGHT"),
    ("KNEE_RIGHT", "ANKLE_RIGHT"),
)
NUM_LINKS = len(LINKS)
LINK_NAMES: tuple[str, ...] = tuple(f"{a}->{b}" for a, b in LINKS)
LINK_FROM = tuple(JOINT_INDEX[a] for a, _ in LINKS)
LINK_TO = tuple(JOINT_INDEX[b] for _, b in LINKS)

# Left/right mirror: the joint that takes each joint's place when a recording is mirrored
# (x negated, left and right swapped).
MIRROR_JOINT = tuple(
    JOINT_INDEX[n.replace("LEFT", "@").replace("RIGHT", "LEFT").replace("@", "RIGHT")]
    for n in JOINT_NAMES
)

_EPS = 1e-9


def _safe_normalize(v, axis=-1, xp=jnp):
    """Unit vectors along ``axis``; a zero vector stays zero instead of becoming NaN."""
    norm = xp.sqrt(xp.sum(v * v, axis=axis, keepdims=True)) if xp is np else jnp.linalg.norm(v, axis=axis, keepdims=True)
    return v / xp.maximum(norm, _EPS)


def robot_frame(joints, xp=jnp):
    """The paper's robot frame (Fig. 4) from world positions with z up.

    Args:
      joints: [..., 16, 3] joint positions in metres, in a world frame whose z axis is vertical.
    Returns:
      (origin [..., 3], rotation [..., 3, 3]) with the frame's x, y, z axes as the ROWS of
      ``rotation``, so ``rotation @ (p - origin)`` gives p in the robot frame.
    xp: the array module, jax.numpy (default) or numpy (float64, each row computed alone, so a
      row's value does not depend on the batch it is in).
    """
    joints = xp.asarray(joints)
    hip_l = joints[..., JOINT_INDEX["HIP_LEFT"], :]
    hip_r = joints[..., JOINT_INDEX["HIP_RIGHT"], :]
    origin = 0.5 * (hip_l + hip_r)
    across = hip_r - hip_l
    x_axis = _safe_normalize(across * xp.asarray([1.0, 1.0, 0.0], dtype=across.dtype), xp=xp)
    z_axis = xp.broadcast_to(xp.asarray([0.0, 0.0, 1.0], dtype=x_axis.dtype), x_axis.shape)
    y_axis = xp.cross(z_axis, x_axis)
    rotation = xp.stack([x_axis, y_axis, z_axis], axis=-2)
    return origin, rotation


def to_robot_frame(joints):
    """Joint positions expressed in the robot frame: [..., 16, 3] -> [..., 16, 3] (metres)."""
    joints = jnp.asarray(joints)
    origin, rotation = robot_frame(joints)
    return jnp.einsum("...ij,...kj->...ki", rotation, joints - origin[..., None, :])


def link_postures(joints, xp=jnp):
    """Link postures (Eq. 1): unit vectors from joint l to joint m of each link, in the robot frame.

    phi_i = R (p_m - p_l) / ||p_m - p_l||, with R the robot frame's rotation. Translation does not
    matter for a direction, so only the rotation is applied.

    Args:
      joints: [..., 16, 3] positions (metres) in a z-up world frame, ordered as JOINT_NAMES.
      xp: jax.numpy (default) or numpy (see :func:`robot_frame`).
    Returns:
      [..., 11, 3] unit vectors (dimensionless), ordered as LINKS.
    """
    joints = xp.asarray(joints)
    _, rotation = robot_frame(joints, xp=xp)
    tails = joints[..., xp.asarray(LINK_FROM), :]
    heads = joints[..., xp.asarray(LINK_TO), :]
    world_dirs = _safe_normalize(heads - tails, xp=xp)
    if xp is np:  # elementwise products summed per row: no batched matrix product
        return np.sum(rotation[..., None, :, :] * world_dirs[..., :, None, :], axis=-1)
    return jnp.einsum("...ij,...kj->...ki", rotation, world_dirs)


def mirror_joints(joints):
    """Mirror a skeleton left-right in the robot frame: negate x and swap LEFT/RIGHT joints.

    Args:
      joints: [..., 16, 3] positions in the robot frame (see :func:`to_robot_frame`).
    Returns:
      [..., 16, 3] the mirrored skeleton, again in the robot frame.
    """
    joints = jnp.asarray(joints)
    flipped = joints * jnp.asarray([-1.0, 1.0, 1.0], dtype=joints.dtype)
    return flipped[..., jnp.asarray(MIRROR_JOINT), :]
