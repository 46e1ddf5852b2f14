"""Motion capture readers: every supported file becomes a :class:`Recording` of the 16 joints.

``read(path, format="auto", *, up_axis=None, bvh_name_map=None, bvh_scale=None, body=None)``
returns joints [T, 16, 3] in metres in a right-handed z-up world frame, time on the file's own
clock, the source frame of every row and a per-joint confidence. Formats (see each module):

- ``utkinect``: UTKinect-Action3D ``joints_*.txt`` (Kinect v1, 61 numbers per line).
- ``msr3d``: MSR Action3D ``*_skeleton3D.txt`` (20 lines ``x y z c`` per frame).
- ``msrc12``: MSRC-12 ``*.csv`` (81 numbers per line, microsecond timestamps).
- ``ntu``: NTU RGB+D ``*.skeleton`` (Kinect v2, 25 joints).
- ``bvh``: BVH by forward kinematics, any channel order; name map and units configurable.
- ``native``: this project's CSV/NPZ (see :mod:`mjx_imitation.mocap.native`), written by
  :func:`write_native`.

``format="auto"`` detects the format from the content (:func:`detect_format`). Camera-frame
formats default to ``up_axis='y'`` (a level Kinect; BVH too), native to its ``# up:`` comment or
'z'. Bad files raise :class:`~mjx_imitation.errors.InputFileError` naming the file and line; a
path that is not a regular file, or one over ``resources.RECORDING_FILE_MAX_BYTES`` (1 GiB), is
refused before it is read. What is read but looks wrong is kept and reported with an
:class:`~mjx_imitation.errors.InputWarning` and a count on the Recording: frames dropped because
the clock jumps back (``clock_jumps``, ``dropped_frames``) and frames no standing person makes
(``implausible_frames``: upside down, lying or collapsed; :mod:`mjx_imitation.mocap.plausibility`).
A recording's frame count, and a native NPZ's declared array sizes, are bounded
(:mod:`mjx_imitation.mocap.limits`, the ``limits=`` argument): over a bound, a one-line
RecordingLimitError before the arrays are allocated.
"""

from __future__ import annotations

from pathlib import Path

from mjx_imitation import resources
from mjx_imitation.errors import ConfigError
from mjx_imitation.mocap import bvh, msr3d, msrc12, native, ntu, utkinect
from mjx_imitation.mocap.auto import FORMATS, detect_format
from mjx_imitation.mocap.limits import RecordingLimits, check_frames
from mjx_imitation.mocap.native import write_native
from mjx_imitation.mocap.recording import Recording, robot_frame_np, up_rotation

__all__ = [
    "FORMATS",
    "Recording",
    "RecordingLimits",
    "detect_format",
    "read",
    "robot_frame_np",
    "up_rotation",
    "write_native",
]


def read(
    path,
    format: str = "auto",
    *,
    up_axis=None,
    bvh_name_map: dict[str, str] | None = None,
    bvh_scale: float | str | None = None,
    body: int | str | None = None,
    limits: RecordingLimits | None = None,
) -> Recording:
    """Read a motion capture file into a :class:`Recording` (16 joints, metres, z up).

    Args:
      path: the file.
      format: 'auto' (by content) or one of :data:`FORMATS`.
      up_axis: the file's vertical axis ('y', '-y', 'z', ... or a 3-vector for a tilted camera);
        None uses the format's default ('y' for Kinect-style camera frames and BVH, the file's
        ``# up:`` declaration or 'z' for native).
      bvh_name_map: BVH only: {BVH joint name: one of the 16 JOINT_NAMES}, over the defaults.
      bvh_scale: BVH only: metres per file unit, or 'm', 'cm', 'mm', 'inch', 'cmu'; None
        detects the unit from the skeleton's size.
      body: NTU only: which body (0-based order of appearance, or the bodyID string); None
        takes the body present in the most frames.
      limits: the bounds of a recording (:class:`~mjx_imitation.mocap.limits.RecordingLimits`,
        default its defaults): more than ``limits.max_frames`` frames is refused
        (RecordingLimitError), a native file before its arrays are allocated, another format
        once parsed; a native NPZ also by the bytes its arrays declare.
    """
    if not isinstance(format, str) or format.lower() not in ("auto",) + FORMATS:
        raise ConfigError(
            f"unknown mocap format {format!r}: expected one of auto, {', '.join(FORMATS)}"
        )
    fmt = format.lower()
    path = Path(path)
    # A regular file of bounded size: /dev/zero or a pipe would be read without end.
    resources.check_input_file(path, resources.RECORDING_FILE_MAX_BYTES, "motion capture")
    if fmt == "auto":
        fmt = detect_format(path)
    limits = limits or RecordingLimits()
    if fmt == "bvh":
        rec = bvh.read(path, up_axis=up_axis, name_map=bvh_name_map, scale=bvh_scale)
    elif fmt == "ntu":
        rec = ntu.read(path, up_axis=up_axis, body=body)
    elif fmt == "native":
        rec = native.read(path, up_axis=up_axis, limits=limits)
    else:
        rec = {"utkinect": utkinect, "msr3d": msr3d, "msrc12": msrc12}[fmt].read(path, up_axis=up_axis)
    check_frames(path, int(rec.metadata.get("frames_in_file", len(rec))), limits)
    return rec
