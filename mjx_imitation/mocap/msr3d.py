"""MSR Action3D skeleton files (``aAA_sSS_eEE_skeleton3D.txt``, real-world coordinates).

Format: whitespace text, 20 lines per frame, each line ``x y z c`` (metres, camera frame, and a
tracking confidence c in 0..1). Frame index = (non-blank line index) // 20; no timestamps.
Joint order (MSR Action3D): 0 SHOULDER_LEFT, 1 SHOULDER_RIGHT, 2 SHOULDER_CENTER, 3 SPINE,
4 HIP_LEFT, 5 HIP_RIGHT, 6 HIP_CENTER, 7 ELBOW_LEFT, 8 ELBOW_RIGHT, 9 WRIST_LEFT,
10 WRIST_RIGHT, 11 HAND_LEFT, 12 HAND_RIGHT, 13 KNEE_LEFT, 14 KNEE_RIGHT, 15 ANKLE_LEFT,
16 ANKLE_RIGHT, 17 FOOT_LEFT, 18 FOOT_RIGHT, 19 HEAD.

Reading: ``time = frame_index / 15`` s (about 15 Hz per the dataset paper), ``source_frame`` the
0-based frame index (the unit of ``labels.csv``), all-zero frames dropped. ``confidence`` is the
file's c as is. Note: in this dataset c is about 0 in ~90% of frames for SHOULDER_CENTER, SPINE
and HIP_CENTER although their positions are consistent, so do not drop joints on c alone.
Camera frame as the other Kinect-style files: +y up by default, rotated to +z.
"""

from __future__ import annotations

import numpy as np

from mjx_imitation.errors import InputFileError
from mjx_imitation.mocap.recording import Recording, finish, read_table_file
from mjx_imitation.skeleton import JOINT_NAMES

FRAME_RATE_HZ = 15.0
JOINTS_PER_FRAME = 20

MSR3D_JOINTS: tuple[str, ...] = (
    "SHOULDER_LEFT",
    "SHOULDER_RIGHT",
    "SHOULDER_CENTER",
    "SPINE",
    "HIP_LEFT",
    "HIP_RIGHT",
    "HIP_CENTER",
    "ELBOW_LEFT",
    "ELBOW_RIGHT",
    "WRIST_LEFT",
    "WRIST_RIGHT",
    "HAND_LEFT",
    "HAND_RIGHT",
    "KNEE_LEFT",
    "KNEE_RIGHT",
    "ANKLE_LEFT",
    "ANKLE_RIGHT",
    "FOOT_LEFT",
    "FOOT_RIGHT",
    "HEAD",
)
MSR3D_TO_16 = tuple(MSR3D_JOINTS.index(n) for n in JOINT_NAMES)

WHAT = "x y z confidence of one joint"


def read(path, *, up_axis=None) -> Recording:
    """Read an MSR Action3D skeleton file. See the module docstring for the rules."""
    path, up, values, linenos = read_table_file(
        path,
        up_axis,
        4,
        WHAT,
        column_names=lambda k: ("x", "y", "z", "confidence")[k],
        empty=f"empty file: expected {JOINTS_PER_FRAME} lines of 4 numbers ({WHAT}) per frame",
    )
    n = values.shape[0]
    if n % JOINTS_PER_FRAME:
        nf, rest = divmod(n, JOINTS_PER_FRAME)
        raise InputFileError(
            path,
            f"truncated frame: expected {JOINTS_PER_FRAME} joint lines per frame, "
            f"frame {nf} (0-based) has {rest}",
            int(linenos[-1]),
        )
    frames = values.reshape(-1, JOINTS_PER_FRAME, 4)[:, list(MSR3D_TO_16), :]
    conf = frames[..., 3]
    bad = np.flatnonzero((conf < 0) | (conf > 1))
    if bad.size:
        f, j = divmod(int(bad[0]), len(JOINT_NAMES))
        row = f * JOINTS_PER_FRAME + MSR3D_TO_16[j]
        raise InputFileError(
            path,
            f"expected a confidence between 0 and 1 in column 4, got {values[row, 3]:g}",
            int(linenos[row]),
        )
    all_zero = np.all(values[:, :3].reshape(-1, JOINTS_PER_FRAME, 3) == 0.0, axis=(1, 2))
    idx = np.arange(frames.shape[0])
    return finish(
        path,
        "msr3d",
        time=idx / FRAME_RATE_HZ,
        joints=frames[..., :3],
        source_frame=idx,
        confidence=conf,
        up=up,
        lines=linenos[::JOINTS_PER_FRAME],
        untracked_mask=all_zero,
        metadata={
            "clock": "frame index / 15 Hz",
            "frame_rate_hz": FRAME_RATE_HZ,
            "units": "m",
            "source_joints": "MSR Action3D (20)",
        },
    )
