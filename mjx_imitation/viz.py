"""Visualisation with rerun: recordings, their segmentation and the robot, and training runs.

``mjx-imitation view DIR|FILE [FILE ...] --save OUT.rrd [--spawn]`` writes one rerun recording
(``.rrd``) holding every input under its own entity prefix ``/<name>`` (the file's stem or the
run directory's name, made entity-safe). Nothing here needs a display: the viewer is spawned only
with ``--spawn`` and only where a display exists.

rerun is imported only inside the functions of this module (the GPU machines lack it), so
importing :mod:`mjx_imitation.viz` never fails; calling it without rerun raises a
:class:`~mjx_imitation.errors.ConfigError` that says how to install it.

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
:func:`mjx_imitation.rollout.play_mujoco` (``rollout.mujoco_frames``, with the servo commands of
:func:`mjx_imitation.rollout.commands_for`); at the next segment the robot is set down afresh
beside the human, facing the human's way at that moment (the robot model faces its +x). Over an
unlabelled stretch it holds its last pose.

Entity layout of a training run DIR, read through :mod:`mjx_imitation.rundir` (timelines
``update``: learning update u = 0 .. U, the final via-points' trial at u = U, as in report.md;
and ``sim_time``: seconds of the replayed walk)::

  /<name>/curves/<curve>/<group>         Scalars per update: the group's mean over its runs of
                                         the report's curves (report.CURVES): distance (m),
                                         falls_per_trial (perturbed trials, updates 0 .. u),
                                         e_m (m) and similarity (S_m), one series per group
  /<name>/walks/<group>/robot            Transform3D (static): the group's lane and the scale
  /<name>/walks/<group>/robot/bodies/... as above: the best run's final via-points replayed on
                                         sim_time, and its first pose at update 0 (so the robots
                                         keep their limbs on the update timeline)
  /<name>/walks/<group>/distance         Scalars per control step: forward distance (m)
  /<name>/walks/<group>/info             TextLog: which run, its final trial, the replayed result

The best run of a group is the one with the highest final E_M (``report.best_runs``, the run
``export`` picks); its via-points are the latest checkpoint's (``rundir.restore``), the final
ones once the run is done. The blueprint opens a run on the ``update`` timeline (the learning
curves).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mjx_imitation import palette, skeleton
from mjx_imitation.errors import ConfigError, InputFileError, RecordingTooShortError

__all__ = [
    "open_stream",
    "close_stream",
    "log_recording",
    "log_run",
    "save",
    "summarize_rrd",
    "entity_part",
    "has_display",
    "simulate_poses",
    "robot_geometry",
    "RECORDING_TIMELINE",
    "UPDATE_TIMELINE",
    "SIM_TIMELINE",
]

RECORDING_TIMELINE = "file_time"
UPDATE_TIMELINE = "update"
SIM_TIMELINE = "sim_time"
DEFAULT_RECORDING_ROBOT_SCALE = 5.0  # 0.34 m robot -> about 1.7 m, a person's height
DEFAULT_RUN_ROBOT_SCALE = 1.0
DEFAULT_ROBOT_OFFSET_M = 1.0  # sideways from the human, metres (world units)
DEFAULT_LANE_M = 0.4  # between the groups' robots in a run view, metres before scaling

_PALETTE = (  # tab10
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)


# ----------------------------------------------------------------------------------------------
# rerun import and streams


def _rr():
    try:
        import rerun as rr
    except ImportError:
        raise ConfigError(
            "the view command needs rerun-sdk: pip install 'mjx-imitation[viz]' (rerun-sdk>=0.24)"
        ) from None
    return rr


def has_display() -> bool:
    """Whether a viewer window could open here (X11/Wayland on Linux; assumed elsewhere)."""
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def _check_sinks(save: str | Path | None, spawn: bool) -> Path | None:
    """Refuse what :func:`open_stream` cannot open: no sink at all, ``spawn`` without a display, a
    ``save`` that is not a .rrd file name or is a directory (ConfigError). Returns ``save`` as a
    Path (None stays None)."""
    if save is None and not spawn:
        raise ConfigError("view: give --save FILE.rrd (or --spawn to open the viewer on a display)")
    if spawn and not has_display():
        raise ConfigError("view: --spawn needs a display (no DISPLAY or WAYLAND_DISPLAY here); "
                          "use --save FILE.rrd and open it with `rerun FILE.rrd` elsewhere")
    if save is None:
        return None
    save = Path(save)
    if save.suffix.lower() != ".rrd":
        raise ConfigError(f"view: --save expects a .rrd file name, got {str(save)!r}")
    if save.is_dir():
        raise ConfigError(f"view: --save {save} is a directory")
    return save


def open_stream(save: str | Path | None = None, spawn: bool = False,
                application_id: str = "mjx_imitation"):
    """A new :class:`rerun.RecordingStream` writing to ``save`` (.rrd) and/or a spawned viewer.

    rerun writes ``save`` as it logs (:func:`save` writes a temporary beside its output instead).
    Raises ConfigError when neither is asked for, or when ``spawn`` is asked without a display.
    """
    rr = _rr()
    save = _check_sinks(save, spawn)
    if save is not None:
        save.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id)
    sinks = []
    if spawn:
        try:
            rec.spawn(connect=False)
        except Exception as err:  # no viewer executable, port in use, ...
            raise ConfigError(f"view: could not spawn the rerun viewer: {err}") from None
        sinks.append(rr.GrpcSink())
    if save is not None:
        sinks.append(rr.FileSink(str(save)))
    rec.set_sinks(*sinks)
    return rec


def close_stream(rec) -> None:
    """Flush everything logged and close the stream's sinks (the .rrd is complete after this)."""
    rec.flush()
    rec.disconnect()


def _stream(rec):
    if rec is not None:
        return rec
    rr = _rr()
    rec = rr.get_global_data_recording()
    if rec is None:
        raise ConfigError("viz: pass rec= (viz.open_stream(...)) or call rr.init(...) first")
    return rec


def entity_part(text: str) -> str:
    """A string made safe as one entity path part (letters, digits, '_', '-', '.')."""
    out = re.sub(r"[^A-Za-z0-9_.\-]+", "_", str(text)).strip("_")
    return out or "_"


def _color(i: int) -> tuple[int, int, int]:
    return _PALETTE[i % len(_PALETTE)]


def _send_scalars(rec, path: str, timeline: str, t, values, *, sequence: bool = False) -> None:
    rr = _rr()
    t = np.asarray(t)
    idx = (rr.TimeColumn(timeline, sequence=t.astype(np.int64)) if sequence
           else rr.TimeColumn(timeline, duration=t.astype(np.float64)))
    rec.send_columns(path, indexes=[idx],
                     columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)))


def _duration_col(timeline: str, t):
    return _rr().TimeColumn(timeline, duration=np.asarray(t, np.float64))


# ----------------------------------------------------------------------------------------------
# Robot geometry and poses


def _xyzw(wxyz) -> np.ndarray:
    """MuJoCo quaternions (w, x, y, z) -> rerun's (x, y, z, w), any leading shape."""
    q = np.asarray(wxyz, np.float64)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def _quat_rotate(wxyz, v) -> np.ndarray:
    w, x, y, z = np.asarray(wxyz, np.float64)
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    return r @ np.asarray(v, np.float64)


def robot_geometry(model) -> list[dict]:
    """The MJCF geoms of the robot's bodies (the floor excluded), as rerun shapes.

    Returns one dict per geom: body (name), name, kind ('box', 'capsule', 'sphere', 'ellipsoid',
    'cylinder'), size (MuJoCo geom_size), pos and quat (wxyz) in the body frame, rgba [0, 1].
    Geoms of other types (planes, meshes, ...) are left out.
    """
    import mujoco

    kinds = {
        int(mujoco.mjtGeom.mjGEOM_BOX): "box",
        int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
        int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
        int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
        int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    }
    out = []
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        kind = kinds.get(int(model.geom_type[g]))
        if body == 0 or kind is None:
            continue
        name = model.geom(g).name or f"geom_{g}"
        out.append({
            "body": model.body(body).name, "body_id": body, "name": name, "kind": kind,
            "size": np.array(model.geom_size[g], np.float64),
            "pos": np.array(model.geom_pos[g], np.float64),
            "quat": np.array(model.geom_quat[g], np.float64),
            "rgba": np.array(model.geom_rgba[g], np.float64),
        })
    return out


def _geom_archetype(geom: dict):
    rr = _rr()
    size, pos, quat = geom["size"], geom["pos"], geom["quat"]
    color = [tuple(int(round(255 * c)) for c in geom["rgba"])]
    q = [_xyzw(quat)]
    if geom["kind"] == "box":
        return rr.Boxes3D(half_sizes=[size[:3]], centers=[pos], quaternions=q, colors=color,
                          fill_mode="solid")
    if geom["kind"] == "sphere":
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], centers=[pos], quaternions=q,
                               colors=color, fill_mode="solid")
    if geom["kind"] == "ellipsoid":
        return rr.Ellipsoids3D(half_sizes=[size[:3]], centers=[pos], quaternions=q, colors=color,
                               fill_mode="solid")
    if geom["kind"] == "capsule":
        # MuJoCo: centred on pos along the local z axis, half-length size[1]; rerun: from the
        # translation along +z for `length`.
        half = size[1]
        start = pos - _quat_rotate(quat, [0.0, 0.0, half])
        return rr.Capsules3D(lengths=[2 * half], radii=[size[0]], translations=[start],
                             quaternions=q, colors=color)
    if geom["kind"] == "cylinder":
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], centers=[pos],
                              quaternions=q, colors=color, fill_mode="solid")
    raise ValueError(geom["kind"])


def _commands(viaset, spec):
    """(start [J], commands [T, J]) rad of a via-point set, as float64 numpy
    (``rollout.mujoco_commands``)."""
    from mjx_imitation import rollout

    start, cmds = rollout.mujoco_commands(viaset, spec)
    return np.asarray(start, np.float64), np.asarray(cmds, np.float64)


class _PoseRecorder:
    """An ``on_frame`` hook of the MuJoCo C playback (``rollout.mujoco_frames``) that keeps every
    body's pose, the KINECT-named sites, the distance and the fall latch of each frame."""

    def __init__(self, model, frames: int, control_dt: float):
        from mjx_imitation import robot

        self.site_ids = robot.site_ids(model)
        self.out = {
            "time": np.arange(frames) * control_dt,
            "xpos": np.zeros((frames, model.nbody, 3)),
            "xquat": np.zeros((frames, model.nbody, 4)),
            "sites": np.zeros((frames, skeleton.NUM_JOINTS, 3)),
            "distance": np.zeros(frames),
            "fell": np.zeros(frames, bool),
        }

    def __call__(self, frame) -> None:
        k, out = frame.step, self.out
        out["xpos"][k] = frame.data.xpos
        out["xquat"][k] = frame.data.xquat
        out["sites"][k] = frame.data.site_xpos[self.site_ids]
        out["distance"][k] = frame.distance
        out["fell"][k] = frame.fell


def simulate_poses(model, viaset, seconds: float, physics=None) -> dict:
    """Play a via-point set in MuJoCo C and record every body's pose per control step.

    The playback is :func:`mjx_imitation.rollout.play_mujoco` itself (its per-frame hook records
    the poses), so the distance and the fall are the ones ``play --engine mujoco`` reports. Row 0
    is the initial pose (t = 0), row k the state after k control steps (t = k control_dt).

    Returns numpy arrays: time [T+1] (s), xpos [T+1, nbody, 3], xquat [T+1, nbody, 4] (wxyz),
    sites [T+1, 16, 3] (the KINECT-named sites), distance [T+1] (m, forward along the start
    heading), fell [T+1] (latched, robot.fallen; False at t = 0).
    """
    from mjx_imitation import robot, rollout

    physics = physics or robot.PhysicsConfig()
    spec = rollout.RolloutSpec.from_seconds(max(seconds, physics.control_dt), physics)
    recorder = _PoseRecorder(model, spec.num_control_steps + 1, spec.control_dt)
    rollout.play_mujoco(model, viaset, spec, on_frame=recorder)
    return recorder.out


def _simulate(model, start, commands, spec) -> dict:
    """:func:`simulate_poses` for servo commands already made (``rollout.mujoco_frames``, the
    playback loop of ``play_mujoco``): start [J], commands [T, J] rad; T + 1 rows."""
    from mjx_imitation import rollout

    recorder = _PoseRecorder(model, len(commands) + 1, spec.control_dt)
    for frame in rollout.mujoco_frames(model, start, commands, spec):
        recorder(frame)
    return recorder.out


def _log_robot_static(rec, root: str, model, geometry: list[dict]) -> None:
    rr = _rr()
    for g in geometry:
        rec.log(f"{root}/bodies/{entity_part(g['body'])}/{entity_part(g['name'])}",
                _geom_archetype(g), static=True)
    rec.log(f"{root}/skeleton/joints",
            rr.Points3D.from_fields(radii=[0.005], colors=[(255, 60, 60)]), static=True)
    rec.log(f"{root}/skeleton/links",
            rr.LineStrips3D.from_fields(radii=[0.0025], colors=[(255, 60, 60)]), static=True)


def _log_robot_poses(rec, root: str, model, t_abs, sim: dict, timeline: str,
                     sequence: bool = False) -> None:
    """Per-step body transforms and site skeleton under ``root`` at absolute times ``t_abs``
    (seconds; or sequence numbers on a sequence timeline)."""
    rr = _rr()
    idx = [rr.TimeColumn(timeline, sequence=np.asarray(t_abs, np.int64)) if sequence
           else _duration_col(timeline, t_abs)]
    for b in range(1, model.nbody):
        rec.send_columns(
            f"{root}/bodies/{entity_part(model.body(b).name)}", indexes=idx,
            columns=rr.Transform3D.columns(translation=sim["xpos"][:, b],
                                           quaternion=_xyzw(sim["xquat"][:, b])),
        )
    _send_skeleton(rec, f"{root}/skeleton", idx, sim["sites"])


def _send_skeleton(rec, root: str, idx, joints) -> None:
    rr = _rr()
    joints = np.asarray(joints, np.float64)
    n = len(joints)
    rec.send_columns(f"{root}/joints", indexes=idx,
                     columns=rr.Points3D.columns(positions=joints.reshape(-1, 3))
                     .partition(np.full(n, skeleton.NUM_JOINTS)))
    a = joints[:, np.asarray(skeleton.LINK_FROM)]
    b = joints[:, np.asarray(skeleton.LINK_TO)]
    strips = np.stack([a, b], axis=2).reshape(-1, 2, 3)  # [n * 11, 2, 3]
    rec.send_columns(f"{root}/links", indexes=idx,
                     columns=rr.LineStrips3D.columns(strips=list(strips))
                     .partition(np.full(n, skeleton.NUM_LINKS)))


# ----------------------------------------------------------------------------------------------
# Recordings


def _joint_colors() -> list[tuple[int, int, int]]:
    return [(70, 130, 230) if "LEFT" in n else (230, 80, 60) if "RIGHT" in n else (220, 220, 220)
            for n in skeleton.JOINT_NAMES]


def _link_colors() -> list[tuple[int, int, int]]:
    return [(70, 130, 230) if "LEFT" in a else (230, 80, 60) if "RIGHT" in a else (200, 200, 200)
            for a, _ in skeleton.LINKS]


def _segment(recording, repertoire=None):
    """The segmentation of a recording (a seam tests replace: it is the slow part)."""
    from mjx_imitation import segmentation

    return segmentation.segment_recording(recording, repertoire)


def _runs_of(labels: Sequence[str]) -> list[tuple[int, int]]:
    labels = list(labels)
    out, a = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[a]:
            out.append((a, i))
            a = i
    return out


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


def _human_frame(joints_t: np.ndarray):
    """(pelvis xy [2], forward unit [2], right unit [2]) of one frame (the paper's robot frame)."""
    hl = joints_t[skeleton.JOINT_INDEX["HIP_LEFT"]]
    hr = joints_t[skeleton.JOINT_INDEX["HIP_RIGHT"]]
    right = (hr - hl)[:2]
    norm = np.linalg.norm(right)
    right = right / norm if norm > 1e-9 else np.array([1.0, 0.0])
    forward = np.array([-right[1], right[0]])  # z x right
    return 0.5 * (hl + hr)[:2], forward, right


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
        _log_labels(rec, f"{root}/truth/label", tt, fr["label"], demonstrator.MOTIONS)
        _log_series(rec, f"{root}/truth/period", tt, fr["period"], "true period (s)",
                    (255, 200, 40))
        _log_series(rec, f"{root}/truth/phase", tt, fr["phase"], "true phase (cycles)",
                    (40, 200, 255), points=True)
        summary["truth"] = str(sidecar)
    except (OSError, KeyError, ValueError, TypeError) as err:
        summary["warnings"].append(f"{sidecar}: ground truth not shown: {err}")


def _log_recording_robot(rec, root, t, joints, segs, scale, offset_m, physics) -> None:
    from mjx_imitation import playback, robot as robot_lib, rollout
    from mjx_imitation.segments import segment_ends

    rr = _rr()
    physics = physics or robot_lib.PhysicsConfig()
    model = robot_lib.load_model(physics)
    robot_root = f"{root}/robot"
    _log_robot_static(rec, robot_root, model, robot_geometry(model))
    # The floor under the human: the lowest ankles less an ankle height (Winter: 0.039 H).
    ankles = joints[:, [skeleton.JOINT_INDEX["ANKLE_LEFT"], skeleton.JOINT_INDEX["ANKLE_RIGHT"]], 2]
    head = joints[:, skeleton.JOINT_INDEX["HEAD"], 2]
    height = float(np.nanmedian(head - ankles.min(axis=1))) / 0.88
    floor_z = float(np.nanpercentile(ankles.min(axis=1), 2)) - 0.039 * max(height, 0.5)
    dt = physics.control_dt
    # a segment plays from its first frame to one frame past its last (or to the next segment's
    # start, if sooner); over a stretch without a label the robot holds its last pose
    frame_dt = float(np.median(np.diff(t))) if len(t) > 1 else dt
    ends = segment_ends(segs, frame_dt)
    # one servo-command sequence per motion, for its longest segment (commands are causal, so
    # a shorter segment plays a prefix): one compilation per motion, not per segment
    longest: dict[str, float] = {}
    for s, e in zip(segs, ends):  # the robot plays the segment's module (its style of the motion)
        longest[s.module] = max(longest.get(s.module, 0.0), e - s.start)
    cmds = {}
    for motion, sec in longest.items():
        viaset = playback.load_motion(motion, model)
        spec = rollout.RolloutSpec.from_seconds(max(sec, dt), physics)
        cmds[motion] = (_commands(viaset, spec), spec)
    frames = []
    for s, e in zip(segs, ends):
        (start, commands), spec = cmds[s.module]
        n = max(1, int(math.floor((e - s.start) / dt + 1e-9)))  # poses at s.start + k dt < e
        sim = _simulate(model, start, commands[: n - 1], spec)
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


def _check_scale(scale) -> None:
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
        raise ConfigError(f"view: --robot-scale must be a positive number, got {scale!r}")


# ----------------------------------------------------------------------------------------------
# Training runs


def _curve_name(key: str) -> str:
    from mjx_imitation import report

    c = next(c for c in report.CURVES if c.key == key)
    return f"{c.key}: {c.ylabel}"


def log_run(run_dir, rec=None, *, name: str | None = None, robot: bool = True,
            robot_scale: float = DEFAULT_RUN_ROBOT_SCALE, lane_m: float = DEFAULT_LANE_M,
            seconds: float | None = None) -> dict:
    """Log a training run: learning curves per group and each group's best walk on the robot.

    The run is read through :mod:`mjx_imitation.rundir` (metrics.json by ``read_metrics``, the
    via-points by ``restore``); the curves and the best runs are the report's
    (:func:`mjx_imitation.report.curve`, :func:`mjx_imitation.report.best_runs`).

    Args:
      run_dir: a ``mjx-imitation train`` run directory (metrics.json; checkpoints for the walks).
      rec: the RecordingStream (default: rerun's global one).
      name: the entity prefix (default: the directory's name).
      robot: replay each group's best walk (needs a checkpoint; skipped with a warning if none).
      robot_scale: drawing scale of the robots (default 1: true size).
      lane_m: the groups' robots stand this far apart sideways (metres before scaling).
      seconds: how long each walk plays (default: one trial, ``trial.walking_steps`` steps).
    Returns:
      a summary dict (entity, groups, updates: the last learning update on the curves, best:
      {group: {run, seed, update, final trial and replayed distance/fall}}, warnings).
    Raises:
      rundir.RunDirError: the directory or its metrics.json is missing or malformed.
    """
    from mjx_imitation import report, rundir

    rr = _rr()
    rec = _stream(rec)
    _check_scale(robot_scale)
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise rundir.RunDirError(run_dir, "no such directory")
    doc = rundir.read_metrics(run_dir)
    root = "/" + entity_part(name or run_dir.resolve().name)
    groups = list(doc["groups"])
    labels = np.array([r["group"] for r in doc["runs"]])
    summary: dict = {"input": str(run_dir), "kind": "run", "entity": root, "groups": groups,
                     "updates": None, "final": doc["final"] is not None,
                     "timelines": [UPDATE_TIMELINE, SIM_TIMELINE], "curves": [c.key for c in report.CURVES],
                     "best": {}, "robot_scale": None, "warnings": []}
    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for c in report.CURVES:
        x, values = report.curve(doc, c.key)
        if not len(x):
            continue
        summary["updates"] = max(summary["updates"] or 0, int(x[-1]))
        for gi, g in enumerate(groups):
            sel = labels == g
            if not sel.any():
                continue
            mean, _, _ = report.band(values[sel], c.lower, c.upper)
            path = f"{root}/curves/{c.key}/{entity_part(g)}"
            rec.log(path, rr.SeriesLines(names=[g], colors=[_color(gi)]), static=True)
            _send_scalars(rec, path, UPDATE_TIMELINE, x, mean, sequence=True)
    if summary["updates"] is None:
        summary["warnings"].append("no learning update completed yet: no curves")
    if robot:
        _log_run_walks(rec, root, run_dir, doc, groups, robot_scale, lane_m, seconds, summary)
    return summary


def _log_run_walks(rec, root, run_dir, doc, groups, scale, lane_m, seconds, summary) -> None:
    from mjx_imitation import report, rundir

    rr = _rr()
    try:
        run = rundir.restore(run_dir)
    except (rundir.RunDirError, ConfigError) as err:
        summary["warnings"].append(f"best walks not shown: {err}")
        return
    setup, u = run.setup, run.learning_update
    final = doc["final"]
    if final is None:
        summary["warnings"].append(
            f"the run has no final trial yet: the walks are the via-points of the latest checkpoint "
            f"(learning update {u}), each group's run chosen by the E_M of the last measured update")
    elif u != final["update"]:
        summary["warnings"].append(f"the latest checkpoint is learning update {u}, not the final "
                                   f"{final['update']}: its via-points are replayed")
    physics = setup.cfg.physics
    model = setup.model
    geometry = robot_geometry(model)
    seconds = seconds if seconds is not None else setup.spec.seconds
    theta = np.asarray(run.state["theta"])
    layout = setup.layout
    measured = final["per_run"] if final is not None and u == final["update"] else None
    best = report.best_runs(doc)
    for gi, g in enumerate(groups):
        r = best.get(g)
        if r is None:
            continue
        viaset = dataclasses.replace(layout.base, angles=layout.angles_of(theta[r]),
                                     name=f"{layout.base.name} ({g}, run {r})")
        sim = simulate_poses(model, viaset, seconds, physics)
        base = f"{root}/walks/{entity_part(g)}"
        robot_root = f"{base}/robot"
        rec.log(robot_root, rr.Transform3D(translation=[0.0, -gi * lane_m * scale, 0.0],
                                           scale=float(scale)), static=True)
        _log_robot_static(rec, robot_root, model, geometry)
        _log_robot_poses(rec, robot_root, model, sim["time"], sim, SIM_TIMELINE)
        # On the update timeline the robot stands in its first pose (with its limbs), so the 3D
        # view is not empty beside the learning curves; it walks on sim_time.
        first = {k: v[:1] for k, v in sim.items()}
        _log_robot_poses(rec, robot_root, model, [0], first, UPDATE_TIMELINE, sequence=True)
        rec.log(f"{base}/distance", rr.SeriesLines(names=[g], colors=[_color(gi)]), static=True)
        _send_scalars(rec, f"{base}/distance", SIM_TIMELINE, sim["time"], sim["distance"])
        fell_at = np.flatnonzero(sim["fell"])
        run_row = doc["runs"][r]
        info = {"run": int(r), "seed": int(run_row["seed"]), "w_s": run_row["w_s"], "update": u,
                "distance_m": float(sim["distance"][-1] if not fell_at.size else sim["distance"][fell_at[0]]),
                "fell": bool(fell_at.size),
                "fall_time_s": float(sim["time"][fell_at[0]]) if fell_at.size else None}
        if measured is not None:
            info["final_trial"] = {f: measured[f][r] for f in ("distance", "fell", "e_m", "similarity")}
        text = (f"{g}: best run {r} (seed {info['seed']}), via-points of learning update {u}"
                + ("" if measured is None else
                   "; its final trial (MJX): " + ", ".join(
                       f"{k} {_num(v)}" for k, v in info["final_trial"].items()))
                + f"; replayed here (MuJoCo C) {seconds:.2f} s: distance {info['distance_m']:.3f} m"
                + (f", fell at {info['fall_time_s']:.2f} s" if info["fell"] else ", no fall"))
        rec.send_columns(f"{base}/info", indexes=[_duration_col(SIM_TIMELINE, [0.0]),
                                                  rr.TimeColumn(UPDATE_TIMELINE, sequence=[0])],
                         columns=rr.TextLog.columns(text=[text]))
        summary["best"][g] = info
    summary["robot_scale"] = float(scale)
    summary["walk_seconds"] = float(seconds)


def _num(v) -> str:
    return "n/a" if v is None else f"{float(v):.3f}"


# ----------------------------------------------------------------------------------------------
# Blueprint, save, read back


def _blueprint(summaries: list[dict]):
    import rerun.blueprint as rrb

    tabs = []
    for s in summaries:
        root = s["entity"]
        if s["kind"] == "recording":
            side = [rrb.StateTimelineView(origin=f"{root}/segmentation/label", name="label")]
            if "truth" in s:
                side.append(rrb.StateTimelineView(origin=f"{root}/truth/label", name="true label"))
            side += [
                rrb.TimeSeriesView(origin=f"{root}/segmentation/similarity", name="S per module"),
                rrb.TimeSeriesView(origin=root, name="period (s)",
                                   contents=[f"+ {root}/segmentation/period",
                                             f"+ {root}/truth/period"]),
                rrb.TimeSeriesView(origin=root, name="phase",
                                   contents=[f"+ {root}/segmentation/phase",
                                             f"+ {root}/truth/phase"]),
                rrb.TextLogView(origin=root, name="segments",
                                contents=[f"+ {root}/segmentation/segments",
                                          f"+ {root}/robot/motion"]),
            ]
            tab = rrb.Horizontal(
                rrb.Spatial3DView(origin=root, name="human and robot",
                                  contents=[f"+ {root}/human/**", f"+ {root}/robot/**"]),
                rrb.Vertical(*side), column_shares=[3, 2], name=root.strip("/"))
        else:
            curves = [rrb.TimeSeriesView(origin=f"{root}/curves/{key}", name=_curve_name(key))
                      for key in s["curves"]]
            tab = rrb.Horizontal(
                rrb.Grid(*curves, name="learning curves (timeline update)"),
                rrb.Vertical(rrb.Spatial3DView(origin=f"{root}/walks",
                                               name="best walks (walk on timeline sim_time)"),
                             rrb.TimeSeriesView(origin=f"{root}/walks",
                                                name="replayed distance (m, timeline sim_time)"),
                             row_shares=[3, 1]),
                column_shares=[1, 1], name=root.strip("/"))
        tabs.append(tab)
    # The viewer opens on the first input's own timeline: a run on its learning curves.
    first = summaries[0] if summaries else {"kind": "recording"}
    timeline = UPDATE_TIMELINE if first["kind"] == "run" else RECORDING_TIMELINE
    return rrb.Blueprint(rrb.Tabs(*tabs) if len(tabs) > 1 else tabs[0],
                         rrb.TimePanel(timeline=timeline), collapse_panels=False)


def _unique_names(paths: Sequence[Path]) -> list[str]:
    names, seen = [], {}
    for p in paths:
        base = entity_part(p.resolve().name if p.is_dir() else p.stem)
        k = seen.get(base, 0)
        seen[base] = k + 1
        names.append(base if k == 0 else f"{base}_{k + 1}")
    return names


def save(inputs, out: str | Path | None = None, *, spawn: bool = False, blueprint: bool = True,
         format: str = "auto", robot: bool = True, robot_scale: float | None = None,
         robot_offset_m: float = DEFAULT_ROBOT_OFFSET_M, seconds: float | None = None,
         segmentation: Any = None, progress=None) -> dict:
    """Log recordings and/or run directories into one rerun recording: ``out`` (.rrd) and/or a
    spawned viewer. Returns ``{"rrd": out, "spawned": bool, "inputs": [summary, ...]}``.

    ``out`` is written whole or not at all: rerun writes into a temporary .rrd beside it, renamed
    to ``out`` once the stream is closed and removed on any error or interrupt, so no partial
    recording is left under that name. ``robot_scale`` None uses 5 for recordings and 1 for runs;
    ``segmentation`` is passed to :func:`log_recording` (None: compute; False: skeleton only).
    """
    if isinstance(inputs, (str, Path)):
        inputs = [inputs]
    paths = [Path(p) for p in inputs]
    if not paths:
        raise ConfigError("view: nothing to show (give recordings or a run directory)")
    for p in paths:
        if not p.exists():
            raise InputFileError(p, "no such file or directory")
        if p.is_dir():
            from mjx_imitation import rundir

            if not (p / rundir.METRICS_FILE).exists():
                raise rundir.RunDirError(p, f"not a training run directory (no {rundir.METRICS_FILE})")
            rundir.read_metrics(p)  # malformed: fail before the .rrd is opened
    if robot_scale is not None:
        _check_scale(robot_scale)
    if segmentation not in (None, False) and sum(not p.is_dir() for p in paths) > 1:
        raise ConfigError("viz.save: a precomputed segmentation fits one recording, not several")
    _rr()  # as open_stream: a missing rerun-sdk is said before the outputs are checked
    final = _check_sinks(out, spawn)
    partial = None if final is None else final.with_name(f".{final.stem}.{os.getpid()}.partial.rrd")
    summaries = []
    repertoire = None
    try:
        rec = open_stream(partial, spawn)
        try:
            for p, name in zip(paths, _unique_names(paths)):
                if progress:
                    progress(f"logging {p}")
                if p.is_dir():
                    scale = DEFAULT_RUN_ROBOT_SCALE if robot_scale is None else robot_scale
                    s = log_run(p, rec, name=name, robot=robot, seconds=seconds, robot_scale=scale)
                else:
                    seg = segmentation
                    if seg is None and repertoire is None:
                        from mjx_imitation import segmentation as seg_lib

                        repertoire = seg_lib.build_repertoire()
                    scale = DEFAULT_RECORDING_ROBOT_SCALE if robot_scale is None else robot_scale
                    s = log_recording(
                        p, rec, name=name, format=format, segmentation=seg, repertoire=repertoire,
                        robot=robot, robot_offset_m=robot_offset_m, robot_scale=scale)
                summaries.append(s)
            if blueprint:
                rec.send_blueprint(_blueprint(summaries))
        finally:
            close_stream(rec)
        if partial is not None:
            os.replace(partial, final)  # the recording is complete: under its name at last
    except BaseException:
        if partial is not None:
            partial.unlink(missing_ok=True)
        raise
    return {"rrd": None if out is None else str(out), "spawned": bool(spawn), "inputs": summaries}


def _index_values(col) -> list:
    """A timeline column as Python numbers: seconds (float) for durations and timestamps,
    integers for sequences."""
    import pyarrow as pa

    if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
        unit = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[col.type.unit]
        ints = col.cast(pa.int64()).to_numpy(zero_copy_only=False)
        return [round(float(v) * unit, 9) for v in ints]
    return [int(v) for v in col.to_numpy(zero_copy_only=False)]


def summarize_rrd(path) -> dict[str, dict]:
    """Read a saved .rrd back with rerun's own reader: per entity path, what was logged.

    Returns {entity: {"rows": temporal rows, "static": bool (has static data), "timelines":
    sorted names, "components": sorted names, "times": {timeline: sorted unique values (seconds for
    durations)},
    "instances": {component: [instances per temporal row]}}}. Also lists the blueprint stores
    under the key ``"__blueprints__"`` ({"count": n}).
    """
    _rr()
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    out: dict[str, dict] = {}
    for chunk in reader.stream().to_chunks():
        ent = chunk.entity_path
        e = out.setdefault(ent, {"rows": 0, "static": False, "timelines": set(),
                                 "components": set(), "times": {}, "instances": {}})
        batch = chunk.to_record_batch()
        tl = [n for n in chunk.timeline_names]
        comps = [n for n in batch.schema.names
                 if n not in tl and not n.startswith("rerun.controls")]
        e["components"].update(comps)
        if chunk.is_static:
            e["static"] = True
            continue
        e["rows"] += chunk.num_rows
        e["timelines"].update(tl)
        for name in tl:
            e["times"].setdefault(name, set()).update(_index_values(batch.column(name)))
        for c in comps:
            col = batch.column(c)
            e["instances"].setdefault(c, []).extend(
                0 if v is None else len(v) for v in col.to_pylist())
    for e in out.values():
        e["timelines"] = sorted(e["timelines"])
        e["components"] = sorted(e["components"])
        e["times"] = {k: sorted(v) for k, v in e["times"].items()}
    out["__blueprints__"] = {"count": len(reader.blueprints())}
    return out
