"""Video of a recording of a person: the robot playing each recognised motion, the person beside it.

What ``mjx-imitation render RECORDING`` does, as a library:

  recording (mocap.read) --segmentation.segment_recording--> segments (motion, module, start, end)
    --per segment: the module's via-points played in MuJoCo C (engine_mujoco.mujoco_frames, the one
      playback loop), for the segment's duration--> robot qpos per control step
    --per video frame (the recording's clock, ``fps`` frames per second): the robot's pose of
      the segment playing at that time, and the person's skeleton of the nearest frame, drawn
      beside the robot at the robot's size--> FILE.mp4 and FILE.png (key frames)

The robot continues from where the previous segment left it (its position is carried over; each
segment starts from the module's first via-point, standing, as the repertoire recording does).
Over ``unknown`` frames and between segments it holds its last pose: nothing is imitated there.

The person is drawn in the paper's hip-centred frame (Eq. 1: hips level, facing forward), so what
the video compares is what the similarity S (Eq. 2) compares: link directions, not the person's
path through the room. The skeleton is scaled to the robot's height (0.34 m against the person's
height from the recording, ``viz.geometry.floor_and_height``), faces the robot's way (+x) and
stands ``skeleton_offset_m`` to the robot's right, on the floor the recording's ankles give.
Each frame is labelled with the time, the label and its S.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from mjx_imitation import skeleton
from mjx_imitation.errors import ConfigError

ROBOT_HEIGHT_M = 0.34  # head top above the floor, standing (robot.py's model)

_BONE_RADIUS_M = 0.006  # at the robot's size
_JOINT_RADIUS_M = 0.009
_HUMAN_RGBA = {"LEFT": (0.27, 0.51, 0.90, 1.0), "RIGHT": (0.90, 0.31, 0.24, 1.0),
               "": (0.86, 0.86, 0.86, 1.0)}  # the rerun view's colours: left blue, right red


@dataclasses.dataclass
class RecordingRenderResult:
    """What :func:`render_recording` did.

    frames: video frames written; fps: their rate; key_times: times (s, the recording's clock) of
    the strip's key frames; segments: the segmentation's segments (their ``to_json`` dicts) that
    start within the filmed time, unknown ones included; render_seconds: wall time spent rendering and encoding.
    """

    mp4: Path
    png: Path | None
    frames: int
    fps: float
    start_s: float
    key_times: list
    segments: list
    render_seconds: float


def human_pose_beside(joints_t: np.ndarray, floor_z: float, scale: float,
                      anchor_xy: np.ndarray) -> np.ndarray:
    """The person's joints [16, 3] (m) of one frame, placed beside the robot at its size.

    joints_t: [16, 3] z-up world positions (m). The hip-centred frame of Eq. 1
    (``robot_frame_np``: x right, y forward, z up) is turned so that forward is world +x and right
    is world -y (the robot faces +x); positions are scaled by ``scale`` about the hip centre, whose
    height above ``floor_z`` scales likewise, and the hip centre is put at ``anchor_xy`` [2].
    """
    from mjx_imitation.mocap.recording import robot_frame_np

    origin, axes = robot_frame_np(joints_t)
    local = (joints_t - origin) @ axes.T  # [16, 3]: right, forward, up (m)
    world = np.stack([local[:, 1], -local[:, 0], local[:, 2]], axis=-1) * scale
    return world + np.array([anchor_xy[0], anchor_xy[1], (origin[2] - floor_z) * scale])


def _add_skeleton(scene, points: np.ndarray) -> None:
    """Draw joints [16, 3] as spheres and Eq. 1's 11 links as capsules (decor geoms)."""
    import mujoco

    def add(kind, size, pos, rgba):
        if scene.ngeom >= scene.maxgeom:
            return None
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, kind, np.asarray(size, np.float64), np.asarray(pos, np.float64),
                            np.eye(3).ravel(), np.asarray(rgba, np.float32))
        g.category = mujoco.mjtCatBit.mjCAT_DECOR
        scene.ngeom += 1
        return g

    for (a, b), i, j in zip(skeleton.LINKS, skeleton.LINK_FROM, skeleton.LINK_TO):
        if not (np.all(np.isfinite(points[i])) and np.all(np.isfinite(points[j]))):
            continue  # an untracked joint: no bone rather than a bone to nowhere
        side = "LEFT" if "LEFT" in a else "RIGHT" if "RIGHT" in a else ""
        g = add(mujoco.mjtGeom.mjGEOM_CAPSULE, [_BONE_RADIUS_M, 0, 0], points[i], _HUMAN_RGBA[side])
        if g is not None:
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, _BONE_RADIUS_M,
                                 points[i].astype(np.float64), points[j].astype(np.float64))
    for name, p in zip(skeleton.JOINT_NAMES, points):
        if np.all(np.isfinite(p)):
            side = "LEFT" if "LEFT" in name else "RIGHT" if "RIGHT" in name else ""
            add(mujoco.mjtGeom.mjGEOM_SPHERE, [_JOINT_RADIUS_M] * 3, p, _HUMAN_RGBA[side])


def _robot_tracks(model, segs, ends, physics) -> list[dict]:
    """Per segment (not unknown), in order: {'start', 'end': s on the recording's clock, 'qpos':
    [K, nq] its module played in MuJoCo C from the segment's start to its end (one row per control
    step, ``physics.control_dt``; x, y shifted to go on from the previous track's last pose),
    'segment': the Segment}. The commands are ``viz.geometry.segment_commands``' (as the rerun
    view's robot plays them)."""
    from mjx_imitation import engine_mujoco, rollout
    from mjx_imitation.viz.geometry import segment_commands

    tracks, offset = [], np.zeros(2)
    for s, e, (start, commands, spec) in zip(segs, ends, segment_commands(model, segs, ends, physics)):
        qpos = np.array([f.data.qpos.copy() for f in engine_mujoco.mujoco_frames(model, start, commands, spec)])
        qpos[:, :2] += offset - qpos[0, :2]  # go on from where the last segment left the robot
        offset = qpos[-1, :2].copy()
        tracks.append({"start": s.start, "end": e, "qpos": qpos, "segment": s})
    return tracks


def _robot_qpos_at(t: float, tracks: list[dict], rest: np.ndarray, dt: float) -> tuple[np.ndarray, str]:
    """The robot's qpos at time t (s) and what it is doing: the segment playing at t, else the
    last pose of the latest segment before t (held), else ``rest`` (standing, before any)."""
    current = None
    for tr in tracks:
        if tr["start"] <= t + 1e-9:
            current = tr
        else:
            break
    if current is None:
        return rest, "stands"
    k = int(round((t - current["start"]) / dt))
    if k >= len(current["qpos"]):
        return current["qpos"][-1], "holds"
    return current["qpos"][k], f"plays {current['segment'].module}"


def render_recording(
    path,
    out,
    *,
    format: str = "auto",
    seconds: float | None = None,
    skeleton_beside: bool = True,
    skeleton_offset_m: float = 0.25,
    physics=None,
    settings=None,
    png: str | Path | None | bool = True,
    backend: str | None = None,
    repertoire=None,
) -> RecordingRenderResult:
    """Segment a recording, play each recognised motion on the robot and film it (see module doc).

    Args:
      path: a recording in one of the mocap formats (``format``: 'auto' or a reader's name).
      out: the MP4 path; png: True for ``out`` with suffix .png, a path, or None/False.
      seconds: film this much of the recording from its first frame (default: all of it).
      skeleton_beside: draw the person's skeleton beside the robot; skeleton_offset_m: how far to
        the robot's right (m, at the robot's size).
      physics: the robot's PhysicsConfig (default: defaults); settings: render.RenderSettings.
      repertoire: a built repertoire to segment with (default: built here, ~8 s).
    """
    from mjx_imitation import mocap, robot, segmentation
    from mjx_imitation.viz import render as render_lib
    from mjx_imitation.segmentation.segments import segment_ends
    from mjx_imitation.viz.geometry import floor_and_height

    if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
        raise ConfigError(f"render: --seconds must be > 0, got {seconds!r}")
    if not (math.isfinite(skeleton_offset_m) and skeleton_offset_m >= 0):
        raise ConfigError(f"render: skeleton offset must be >= 0 m, got {skeleton_offset_m!r}")
    settings = settings or render_lib.RenderSettings()
    physics = physics or robot.PhysicsConfig()
    backend = backend or render_lib.select_gl_backend()
    rec = mocap.read(path, format)
    repertoire = repertoire if repertoire is not None else segmentation.build_repertoire()
    seg = segmentation.segment_recording(rec, repertoire)
    t_rec = np.asarray(rec.time, np.float64)
    frame_dt = float(np.median(np.diff(t_rec))) if len(t_rec) > 1 else physics.control_dt
    segs = [s for s in seg.segments if s.motion != segmentation.UNKNOWN]
    model = robot.load_model(physics)
    tracks = _robot_tracks(model, segs, segment_ends(segs, frame_dt), physics)
    rest = robot.standing_qpos(model, np.zeros(model.nu))
    floor_z, height = floor_and_height(np.asarray(rec.joints, np.float64))
    scale = ROBOT_HEIGHT_M / height if math.isfinite(height) and height > 0 else 0.2

    t0 = float(t_rec[0])
    t_end = float(t_rec[-1]) if seconds is None else min(float(t_rec[-1]), t0 + seconds)
    n_frames = int(math.floor((t_end - t0) * settings.fps + 1e-9)) + 1
    times = t0 + np.arange(n_frames) / settings.fps
    key_idx = set(int(i) for i in render_lib.key_frame_indices(n_frames, settings.strip_frames))
    labels = np.asarray(seg.label, dtype=object)
    sims = np.asarray(seg.similarity, np.float64)

    import mujoco

    out = Path(out)
    png_path = out.with_suffix(".png") if png is True else (Path(png) if png else None)
    renderer = render_lib.open_renderer(model, settings.width, settings.height, backend,
                                        settings.shadow_size)
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance = settings.camera_distance * (1.3 if skeleton_beside else 1.0)
    camera.azimuth, camera.elevation = settings.camera_azimuth, settings.camera_elevation
    torso = model.body("torso").id
    keys, lookat, spent = [], None, 0.0
    try:
        with render_lib.Mp4Writer(out, settings.width, settings.height, settings.fps) as writer:
            for i, t in enumerate(times):
                started = time.perf_counter()
                qpos, doing = _robot_qpos_at(float(t), tracks, rest, physics.control_dt)
                data.qpos[:] = qpos
                mujoco.mj_kinematics(model, data)
                robot_xy = np.array(data.xpos[torso][:2])
                human_xy = robot_xy + np.array([0.0, -skeleton_offset_m])
                centre = 0.5 * (robot_xy + human_xy) if skeleton_beside else robot_xy
                lookat = centre if lookat is None else render_lib.follow(
                    lookat, centre, 1.0 / settings.fps, settings.follow_time_constant)
                camera.lookat[:] = (lookat[0], lookat[1], 0.14)
                renderer.update_scene(data, camera)
                render_lib._add_floor_tiles(renderer.scene, lookat, settings.floor_tile,
                                            settings.floor_extent)
                k = int(np.clip(np.searchsorted(t_rec, t), 0, len(t_rec) - 1))
                if k > 0 and abs(t_rec[k - 1] - t) < abs(t_rec[k] - t):
                    k -= 1  # the nearest frame
                if skeleton_beside:
                    person = human_pose_beside(np.asarray(rec.joints[k], np.float64),
                                                          floor_z, scale, human_xy)
                    _add_skeleton(renderer.scene, person)
                j = int(np.clip(np.searchsorted(seg.time, t), 0, len(seg.time) - 1))
                label = str(labels[j]) or "no vote"
                s_text = f", S {sims[j]:.2f}" if math.isfinite(sims[j]) else ""
                raw = renderer.render()
                writer.write(render_lib._label(
                    raw, f"t {t - t0:5.2f} s   person: {label}{s_text}   robot {doing}"))
                if i in key_idx:  # the strip labels its tiles itself, smaller
                    keys.append((float(t - t0), f"{label}{s_text}", raw))
                spent += time.perf_counter() - started
            frames = writer.frames
    finally:
        renderer.close()
    if png_path is not None:
        image = render_lib.strip_image([p for _, _, p in keys],
                                       [f"t = {t:.2f} s: {lab}" for t, lab, _ in keys],
                                       settings.strip_height)
        render_lib.write_png(png_path, image)
    seg_json = [d for d in seg.to_json()["segments"] if d["start"] <= t_end]  # the filmed ones
    return RecordingRenderResult(mp4=out, png=png_path, frames=frames, fps=settings.fps,
                                 start_s=t0, key_times=[t for t, _, _ in keys], segments=seg_json,
                                 render_seconds=spent)
