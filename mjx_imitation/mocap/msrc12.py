"""MSRC-12 Kinect gesture dataset skeleton files (``P*_*_*_p*.csv``), Kinect v1 camera frame.

Format: space-separated text, one line per frame, 81 numbers: a timestamp in microseconds, then
20 joints x (x, y, z, w) in metres in the Kinect SDK v1 order (see
:data:`mjx_imitation.mocap.utkinect.KINECT_V1_JOINTS`); w is the homogeneous coordinate (1).
The first rows (about 20) are all zeros: no skeleton yet.

Reading: ``time = timestamp / 1e6`` s (microseconds, per the dataset README: the median step is
33.15 ms at 30 Hz, and ``.tagstream`` ticks convert to the same microseconds), not shifted;
``source_frame`` is the 0-based row of the csv counting the leading zero rows (the unit of
``labels.csv``); all-zero rows are dropped; a repeated timestamp keeps its first row. Camera
frame as UTKinect (+y up by default, rotated to +z). No confidence in the format: 1 (0 for a
joint with w = 0 or stored as exactly 0, 0, 0).
"""

from __future__ import annotations

import numpy as np

from mjx_imitation.mocap.recording import Recording, finish, kinect_column_name, read_table_file
from mjx_imitation.mocap.utkinect import KINECT_V1_JOINTS, KINECT_V1_TO_16

NCOLS = 1 + 20 * 4
WHAT = "timestamp, 20 joints x 4"
TIMESTAMP_UNIT_S = 1e-6


def tick_to_microseconds(tick):
    """A ``.tagstream`` XQPCTick to the csv's microsecond timestamp (dataset README formula)."""
    return (np.asarray(tick, dtype=np.float64) * 1000 + 49875 / 2) / 49875


def read(path, *, up_axis=None) -> Recording:
    """Read an MSRC-12 skeleton csv. See the module docstring for the rules."""
    path, up, values, linenos = read_table_file(
        path,
        up_axis,
        NCOLS,
        WHAT,
        column_names=kinect_column_name("timestamp", KINECT_V1_JOINTS, "xyzw"),
    )
    j = values[:, 1:].reshape(-1, 20, 4)[:, list(KINECT_V1_TO_16), :]
    conf = (j[..., 3] != 0).astype(np.float64)
    # Rows that were all zero in the file (coordinates and w) are untracked.
    all_zero = np.all(values[:, 1:] == 0.0, axis=1)
    return finish(
        path,
        "msrc12",
        time=values[:, 0] * TIMESTAMP_UNIT_S,
        joints=j[..., :3],
        source_frame=np.arange(values.shape[0]),
        confidence=conf,
        up=up,
        lines=linenos,
        untracked_mask=all_zero,
        metadata={
            "clock": "timestamp (microseconds) / 1e6",
            "frame_rate_hz": 30.0,
            "units": "m",
            "source_joints": "Kinect v1 (20)",
        },
    )
