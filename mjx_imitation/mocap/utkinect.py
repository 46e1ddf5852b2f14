"""UTKinect-Action3D joint files (``joints_sSS_eEE.txt``), Kinect v1 camera frame.

Format: whitespace-separated text, one line per frame, 61 numbers: the frame number (the
Kinect's 30 Hz clock), then 20 joints x (x, y, z) in metres in the Kinect SDK v1 order
(:data:`KINECT_V1_JOINTS`). Only tracked frames were saved, so the frame numbers have gaps
(typically 2-6), and some frame numbers repeat with slightly different values.

Reading: ``time = frame_number / 30`` s (the file's clock, not shifted), ``source_frame`` is the
frame number (the unit of the dataset's ``actionLabel.txt``), a repeated frame number keeps its
first line, all-zero frames are dropped. The camera frame has +y up, +z from the sensor toward
the person and the person's right at larger x; the default ``up_axis='y'`` rotates +y to +z
(+90 degrees about x), so a person facing the sensor faces +y with their right side at +x.
The format has no confidence: 1 for every joint (0 for a joint stored as exactly 0, 0, 0).
"""

from __future__ import annotations

import numpy as np

from mjx_imitation.errors import InputFileError
from mjx_imitation.mocap.recording import Recording, finish, kinect_column_name, read_table_file
from mjx_imitation.skeleton import JOINT_NAMES

FRAME_RATE_HZ = 30.0

# Kinect SDK v1 skeleton order (20 joints).
KINECT_V1_JOINTS: tuple[str, ...] = (
    "HIP_CENTER",
    "SPINE",
    "SHOULDER_CENTER",
    "HEAD",
    "SHOULDER_LEFT",
    "ELBOW_LEFT",
    "WRIST_LEFT",
    "HAND_LEFT",
    "SHOULDER_RIGHT",
    "ELBOW_RIGHT",
    "WRIST_RIGHT",
    "HAND_RIGHT",
    "HIP_LEFT",
    "KNEE_LEFT",
    "ANKLE_LEFT",
    "FOOT_LEFT",
    "HIP_RIGHT",
    "KNEE_RIGHT",
    "ANKLE_RIGHT",
    "FOOT_RIGHT",
)
# Index in the Kinect v1 order of each of the 16 JOINT_NAMES.
KINECT_V1_TO_16 = tuple(KINECT_V1_JOINTS.index(n) for n in JOINT_NAMES)

NCOLS = 1 + 20 * 3
WHAT = "frame, 20 joints x 3"


def read(path, *, up_axis=None) -> Recording:
    """Read a UTKinect-Action3D joints file. See the module docstring for the rules."""
    path, up, values, linenos = read_table_file(
        path,
        up_axis,
        NCOLS,
        WHAT,
        column_names=kinect_column_name("frame number", KINECT_V1_JOINTS, "xyz"),
    )
    frame = values[:, 0]
    bad = np.flatnonzero((frame != np.round(frame)) | (frame < 0))
    if bad.size:
        raise InputFileError(
            path,
            f"expected a whole non-negative frame number in column 1, got {frame[bad[0]]:g}",
            int(linenos[bad[0]]),
        )
    joints20 = values[:, 1:].reshape(-1, 20, 3)
    return finish(
        path,
        "utkinect",
        time=frame / FRAME_RATE_HZ,
        joints=joints20[:, list(KINECT_V1_TO_16), :],
        source_frame=frame.astype(np.int64),
        confidence=None,
        up=up,
        lines=linenos,
        metadata={
            "clock": "frame number / 30 Hz",
            "frame_rate_hz": FRAME_RATE_HZ,
            "units": "m",
            "source_joints": "Kinect v1 (20)",
        },
    )
