"""Logging one recording FILE to rerun: the human skeleton, its segmentation (and a demonstrator's
ground truth) and the robot playing each recognised motion beside the human.

Entity layout of a recording FILE (timeline ``file_time``: seconds on the file's own clock)::

  /<name>                                ViewCoordinates RIGHT_HAND_Z_UP (static)
  /<name>/human/joints                   Points3D, 16 per frame (labels, colours static)
  /<name>/human/links                    LineStrips3D, 11 two-point strips per frame
  /<name>/segmentation/label             StateChange at every change of the label (null: no vote)
  /<name>/segmentation/segments          TextLog, one line per segment, at its start
  /<name>/segmentation/similarity/<m>    Scalars per frame: Eq. 2 S of module m (one per module)
  /<name>/segmentation/label_similarity  Scalars per frame: S of the recognised module
  /<name>/segmentation/period            Scalars per frame (s; NaN = gap: not periodic)
  /<name>/segmentation/phase             Scalars per frame (cycles, [0, 1))
  /<name>/truth/{label,period,phase}     the same from a demonstrator's <stem>.labels.json, if any
  /<name>/robot                          Transform3D at each segment start: where the robot
                                         stands (beside the human, facing the human's way) and
                                         its scale (robot_scale, default 5: the 0.34 m robot
                                         shown at about a person's height)
  /<name>/robot/bodies/<body>            Transform3D per control step (50 Hz): the MuJoCo body
                                         pose (xpos, xquat) while it plays the recognised motion
  /<name>/robot/bodies/<body>/<geom>     Boxes3D / Capsules3D / Ellipsoids3D / Cylinders3D
                                         (static): the MJCF geom, its size and local pose
  /<name>/robot/skeleton/{joints,links}  the robot's 16 KINECT-named sites and 11 links per step
  /<name>/robot/motion                   TextLog: which motion the robot plays, per segment

Each segment of the segmentation is played from the motion's first via-point, standing on the
floor, for the segment's duration, by the MuJoCo C playback loop of
:func:`mjx_imitation.engine_mujoco.play_mujoco` (``engine_mujoco.mujoco_frames``, with the servo commands of
:func:`mjx_imitation.rollout.commands_for`); at the next segment the robot is set down afresh
beside the human, facing the human's way at that moment (the robot model faces its +x). Over an
unlabelled stretch it holds its last pose.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mjx_imitation import palette, skeleton
from mjx_imitation.errors import InputFileError, RecordingTooShortError
from mjx_imitation.viz.geometry import (
    _human_frame, _joint_colors, _link_colors, _runs_of, _simulate, floor_and_height,
    robot_geometry, segment_commands,
)
from mjx_imitation.viz.log import (
    _check_scale, _duration_col, _log_robot_poses, _log_robot_static, _rr, _send_scalars,
    _send_skeleton, _stream, entity_part,
)

RECORDING_TIMELINE = "file_time"
DEFAULT_RECORDING_ROBOT_SCALE = 5.0  # 0.34 m robot -> about 1.7 m, a person's height
DEFAULT_ROBOT_OFFSET_M = 1.0  # sideways from the human, metres (world units)


def _segment(recording, repertoire=None):
    """The segmentation of a recording (a seam tests replace: it is the slow part)."""
    from mjx_imitation import segmentation

    return segmentation.segment_recording(recording, repertoire)


def _log_labels(rec, path: str, t, labels, names: Sequence[str]) -> int:
    """StateChange at every change of a per-frame label ('' -> null state). Returns the rows."""
    rr = _rr()
    rec.log(path, rr.StateConfiguration(values=list(names), labels=list(names),
                                        colors=[palette.motion_rgb(n) for n in names]),
            static=True)
    runs = _runs_of([str(x) for x in labels])
    if not runs:
        return 0
    times = [float(t[a]) for a, _ in runs]
    states = [str(labels[a]) or None for a, _ in runs]
    rec.send_columns(path, indexes=[_duration_col(RECORDING_TIMELINE, times)],
                     columns=rr.StateChange.columns(state=states))
    return len(runs)


def _log_series(rec, path: str, t, values, name: str, color, points: bool = False) -> None:
    rr = _rr()
    style = (rr.SeriesPoints(names=[name], colors=[color], marker_sizes=[1.5]) if points
             else rr.SeriesLines(names=[name], colors=[color]))
    rec.log(path, style, static=True)
    _send_scalars(rec, path, RECORDING_TIMELINE, t, values)


def log_recording(path, rec=None, *, name: str | None = None, format: str = "auto",
                  segmentation: Any = None, repertoire=None, robot: bool = True,
                  robot_scale: float = DEFAULT_RECORDING_ROBOT_SCALE,
                  robot_offset_m: float = DEFAULT_ROBOT_OFFSET_M, physics=None,
                  truth: bool = True) -> dict:
    """Log a recording: the human skeleton, its segmentation and the robot playing each segment.

    Args:
      path: a motion capture file (any format :func:`mjx_imitation.mocap.read` reads).
      rec: the RecordingStream (default: rerun's global one).
      name: the entity prefix (default: the file's stem, made entity-safe).
      format: the mocap format ('auto': detected).
      segmentation: a precomputed :class:`~mjx_imitation.segmentation.SegmentationResult` of this
        file, None to compute it, or False to log the skeleton only.
      repertoire: for the segmentation (default: built once).
      robot: also play the recognised motions on the robot.
      robot_scale: the robot is drawn this many times its size (default 5: person-sized).
      robot_offset_m: the robot stands this far to the human's right (metres).
      physics: :class:`~mjx_imitation.robot.PhysicsConfig` of the replay (default: defaults).
      truth: also log a demonstrator's ground truth (``<stem>.labels.json``) when present.
    Returns:
      a summary dict (entity, frames, duration_s, segments, robot_scale, warnings).
    """
    from mjx_imitation import mocap

    rr = _rr()
    rec = _stream(rec)
    _check_scale(robot_scale)
    path = Path(path)
    if not path.exists():
        raise InputFileError(path, "no such file")
    if path.is_dir():
        raise InputFileError(path, "is a directory, not a recording (nor a training run)")
    recording = mocap.read(path, format)
    root = "/" + entity_part(name or path.stem)
    t = np.asarray(recording.time, np.float64)
    joints = np.asarray(recording.joints, np.float64)
    summary: dict = {"input": str(path), "kind": "recording", "entity": root,
                     "frames": int(len(t)), "duration_s": float(t[-1] - t[0]) if len(t) else 0.0,
                     "timeline": RECORDING_TIMELINE, "segments": [], "robot_scale": None,
                     "warnings": []}
    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(f"{root}/human/joints",
            rr.Points3D.from_fields(labels=list(skeleton.JOINT_NAMES), colors=_joint_colors(),
                                    radii=[0.025], show_labels=False), static=True)
    rec.log(f"{root}/human/links",
            rr.LineStrips3D.from_fields(labels=list(skeleton.LINK_NAMES), colors=_link_colors(),
                                        radii=[0.012], show_labels=False), static=True)
    _send_skeleton(rec, f"{root}/human", [_duration_col(RECORDING_TIMELINE, t)], joints)

    if truth:
        _log_truth(rec, root, path, summary)

    if segmentation is False:
        return summary
    if segmentation is None:
        try:
            segmentation = _segment(recording, repertoire)
        except RecordingTooShortError as err:
            msg = f"not segmented: {err}"
            summary["warnings"].append(msg)
            rec.send_columns(f"{root}/segmentation/segments",
                             indexes=[_duration_col(RECORDING_TIMELINE, t[:1])],
                             columns=rr.TextLog.columns(text=[msg], level=["WARN"]))
            return summary
    res = segmentation
    names = tuple(res.repertoire)
    if len(res.time) != len(t):
        raise ValueError(f"segmentation of {len(res.time)} frames for a recording of {len(t)}")
    seg_root = f"{root}/segmentation"
    _log_labels(rec, f"{seg_root}/label", res.time, res.label,
                tuple(dict.fromkeys(tuple(res.motions) + ("unknown",))))
    for m, mod in enumerate(names):
        _log_series(rec, f"{seg_root}/similarity/{entity_part(mod)}", res.time, res.scores[:, m],
                    mod, palette.motion_rgb(res.motions[m]))
    _log_series(rec, f"{seg_root}/label_similarity", res.time, res.similarity, "S of the label",
                (240, 240, 240))
    _log_series(rec, f"{seg_root}/period", res.time, res.period, "period (s)", (255, 200, 40))
    _log_series(rec, f"{seg_root}/phase", res.time, res.phase, "phase (cycles)", (40, 200, 255),
                points=True)
    segs = list(res.segments)
    if segs:
        text = [f"{s.motion}{f' ({s.module})' if s.module != s.motion else ''}: "
                f"{s.start:.2f}-{s.end:.2f} s, S = {s.similarity:.3f}"
                + (f", period {s.period:.3f} s" if s.period is not None else "")
                + (f", phase {s.phase:.2f}" if s.phase is not None else "") for s in segs]
        rec.send_columns(f"{seg_root}/segments",
                         indexes=[_duration_col(RECORDING_TIMELINE, [s.start for s in segs])],
                         columns=rr.TextLog.columns(text=text, level=["INFO"] * len(segs)))
    summary["segments"] = [{"motion": s.motion, "module": s.module, "start": s.start,
                            "end": s.end} for s in segs]
    segs = [s for s in segs if s.motion != "unknown"]  # the robot has nothing to perform there
    if robot and segs:
        _log_recording_robot(rec, root, t, joints, segs, robot_scale, robot_offset_m, physics)
        summary["robot_scale"] = float(robot_scale)
    return summary


def _log_truth(rec, root: str, path: Path, summary: dict) -> None:
    from mjx_imitation import demonstrator

    sidecar = demonstrator.labels_path(path)
    if not sidecar.exists():
        return
    try:
        doc = demonstrator.read_labels(sidecar)
        fr = doc["frames"]
        tt = np.asarray(fr["time"], np.float64)
        _log_labels(rec, f"{root}/truth/label", tt, fr["label"], demonstrator.motion_names())
        _log_series(rec, f"{root}/truth/period", tt, fr["period"], "true period (s)",
                    (255, 200, 40))
        _log_series(rec, f"{root}/truth/phase", tt, fr["phase"], "true phase (cycles)",
                    (40, 200, 255), points=True)
        summary["truth"] = str(sidecar)
    except (OSError, KeyError, ValueError, TypeError) as err:
        summary["warnings"].append(f"{sidecar}: ground truth not shown: {err}")


def _log_recording_robot(rec, root, t, joints, segs, scale, offset_m, physics) -> None:
    from mjx_imitation import robot as robot_lib
    from mjx_imitation.segmentation.segments import segment_ends

    rr = _rr()
    physics = physics or robot_lib.PhysicsConfig()
    model = robot_lib.load_model(physics)
    robot_root = f"{root}/robot"
    _log_robot_static(rec, robot_root, model, robot_geometry(model))
    floor_z, _ = floor_and_height(joints)  # the floor under the human
    dt = physics.control_dt
    # a segment plays from its first frame to one frame past its last (or to the next segment's
    # start, if sooner); over a stretch without a label the robot holds its last pose
    frame_dt = float(np.median(np.diff(t))) if len(t) > 1 else dt
    ends = segment_ends(segs, frame_dt)
    frames = []
    for s, (start, commands, spec) in zip(segs, segment_commands(model, segs, ends, physics)):
        sim = _simulate(model, start, commands, spec)  # the segment's module (its style of the motion)
        _log_robot_poses(rec, robot_root, model, s.start + sim["time"], sim, RECORDING_TIMELINE)
        k = int(np.clip(np.searchsorted(t, s.start), 0, len(t) - 1))
        pelvis, forward, right = _human_frame(joints[k])
        anchor = np.array([*(pelvis + offset_m * right), floor_z])
        yaw = math.atan2(forward[1], forward[0])  # the robot faces its +x
        frames.append((s.start, anchor, yaw, s.module))
    rec.send_columns(
        robot_root, indexes=[_duration_col(RECORDING_TIMELINE, [f[0] for f in frames])],
        columns=rr.Transform3D.columns(
            translation=np.array([f[1] for f in frames]),
            quaternion=np.array([[0.0, 0.0, math.sin(f[2] / 2), math.cos(f[2] / 2)]
                                 for f in frames]),
            scale=np.full((len(frames), 3), float(scale)),
        ),
    )
    rec.send_columns(
        f"{robot_root}/motion", indexes=[_duration_col(RECORDING_TIMELINE, [f[0] for f in frames])],
        columns=rr.TextLog.columns(text=[f"robot plays {f[3]} (drawn x{scale:g})" for f in frames]),
    )
