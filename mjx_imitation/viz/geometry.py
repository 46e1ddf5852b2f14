"""The numbers behind the rerun view, without rerun: colours, quaternions, the robot's MJCF geoms,
its body poses from the MuJoCo C playback, the human's frame and runs of equal labels.

Everything here returns numpy arrays or plain Python values (MuJoCo quaternions stay w, x, y, z
except where :func:`_xyzw` converts them); :mod:`mjx_imitation.viz.log`,
:mod:`mjx_imitation.viz.recording_view` and :mod:`mjx_imitation.viz.run_view` turn them into rerun
archetypes.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from mjx_imitation import skeleton

_PALETTE = (  # tab10
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)


# ----------------------------------------------------------------------------------------------
# Colours


def _color(i: int) -> tuple[int, int, int]:
    return _PALETTE[i % len(_PALETTE)]


def _joint_colors() -> list[tuple[int, int, int]]:
    return [(70, 130, 230) if "LEFT" in n else (230, 80, 60) if "RIGHT" in n else (220, 220, 220)
            for n in skeleton.JOINT_NAMES]


def _link_colors() -> list[tuple[int, int, int]]:
    return [(70, 130, 230) if "LEFT" in a else (230, 80, 60) if "RIGHT" in a else (200, 200, 200)
            for a, _ in skeleton.LINKS]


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


def _commands(viaset, spec):
    """(start [J], commands [T, J]) rad of a via-point set, as float64 numpy
    (``rollout.mujoco_commands``)."""
    from mjx_imitation import engine_mujoco, rollout

    start, cmds = rollout.mujoco_commands(viaset, spec)
    return np.asarray(start, np.float64), np.asarray(cmds, np.float64)


def segment_commands(model, segs, ends, physics) -> list[tuple[np.ndarray, np.ndarray, object]]:
    """Per segment, what the robot plays over it: (start [J], commands [n - 1, J] rad, spec) of
    the segment's module from the segment's start to ``ends`` (s): n = the control steps (of
    ``physics.control_dt``) at s.start + k dt < end, at least 1 (``engine_mujoco.mujoco_frames`` then
    yields n frames).

    One command sequence per module, for its longest segment; commands are causal, so a shorter
    segment plays a prefix: one compilation per module, not per segment.
    """
    from mjx_imitation import engine_mujoco, playback, rollout

    dt = physics.control_dt
    longest: dict[str, float] = {}
    for s, e in zip(segs, ends):
        longest[s.module] = max(longest.get(s.module, 0.0), e - s.start)
    cmds = {}
    for module, sec in longest.items():
        spec = rollout.RolloutSpec.from_seconds(max(sec, dt), physics)
        cmds[module] = (_commands(playback.load_motion(module, model), spec), spec)
    out = []
    for s, e in zip(segs, ends):
        (start, commands), spec = cmds[s.module]
        n = max(1, int(math.floor((e - s.start) / dt + 1e-9)))
        out.append((start, commands[: n - 1], spec))
    return out


class _PoseRecorder:
    """An ``on_frame`` hook of the MuJoCo C playback (``engine_mujoco.mujoco_frames``) that keeps every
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

    The playback is :func:`mjx_imitation.engine_mujoco.play_mujoco` itself (its per-frame hook records
    the poses), so the distance and the fall are the ones ``play --engine mujoco`` reports. Row 0
    is the initial pose (t = 0), row k the state after k control steps (t = k control_dt).

    Returns numpy arrays: time [T+1] (s), xpos [T+1, nbody, 3], xquat [T+1, nbody, 4] (wxyz),
    sites [T+1, 16, 3] (the KINECT-named sites), distance [T+1] (m, forward along the start
    heading), fell [T+1] (latched, robot.fallen; False at t = 0).
    """
    from mjx_imitation import engine_mujoco, robot, rollout

    physics = physics or robot.PhysicsConfig()
    spec = rollout.RolloutSpec.from_seconds(max(seconds, physics.control_dt), physics)
    recorder = _PoseRecorder(model, spec.num_control_steps + 1, spec.control_dt)
    engine_mujoco.play_mujoco(model, viaset, spec, on_frame=recorder)
    return recorder.out


def _simulate(model, start, commands, spec) -> dict:
    """:func:`simulate_poses` for servo commands already made (``engine_mujoco.mujoco_frames``, the
    playback loop of ``play_mujoco``): start [J], commands [T, J] rad; T + 1 rows."""
    from mjx_imitation import engine_mujoco

    recorder = _PoseRecorder(model, len(commands) + 1, spec.control_dt)
    for frame in engine_mujoco.mujoco_frames(model, start, commands, spec):
        recorder(frame)
    return recorder.out


# ----------------------------------------------------------------------------------------------
# Recordings: label runs and the human's frame


def _runs_of(labels: Sequence[str]) -> list[tuple[int, int]]:
    labels = list(labels)
    out, a = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[a]:
            out.append((a, i))
            a = i
    return out


def floor_and_height(joints: np.ndarray) -> tuple[float, float]:
    """(floor z, body height) in metres of a recording's joints [T, 16, 3] (z up).

    Height: the median head-to-lowest-ankle distance / 0.88 (the head joint sits at about 0.88 H
    above an ankle at 0.039 H; Winter's body-segment proportions). Floor: the 2nd percentile of
    the lowest ankle, less the ankle's height 0.039 H, so a foot lifted in a step does not move it.
    """
    ankles = joints[:, [skeleton.JOINT_INDEX["ANKLE_LEFT"], skeleton.JOINT_INDEX["ANKLE_RIGHT"]], 2]
    head = joints[:, skeleton.JOINT_INDEX["HEAD"], 2]
    height = float(np.nanmedian(head - ankles.min(axis=1))) / 0.88
    floor_z = float(np.nanpercentile(ankles.min(axis=1), 2)) - 0.039 * max(height, 0.5)
    return floor_z, height


def _human_frame(joints_t: np.ndarray):
    """(pelvis xy [2], forward unit [2], right unit [2]) of one frame (the paper's robot frame)."""
    hl = joints_t[skeleton.JOINT_INDEX["HIP_LEFT"]]
    hr = joints_t[skeleton.JOINT_INDEX["HIP_RIGHT"]]
    right = (hr - hl)[:2]
    norm = np.linalg.norm(right)
    right = right / norm if norm > 1e-9 else np.array([1.0, 0.0])
    forward = np.array([-right[1], right[0]])  # z x right
    return 0.5 * (hl + hr)[:2], forward, right
