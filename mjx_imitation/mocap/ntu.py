"""NTU RGB+D ``.skeleton`` files (Kinect v2, 25 joints, camera frame).

Layout (whitespace text): line 1 the number of frames; then per frame a line with the number of
bodies (0, 1, 2, ...); per body one line of 10 values (``bodyID clippedEdges handLeftConfidence
handLeftState handRightConfidence handRightState isRestricted leanX leanY trackingState``), a
line with the joint count (25), and 25 lines of 12 values (``x y z depthX depthY colorX colorY
orientationW orientationX orientationY orientationZ trackingState``), x y z in metres.

Reading: one body is kept: by default the body (bodyID) present in the most frames, the first
to appear on a tie; ``body=`` picks another (0-based order of first appearance, or the bodyID as
a string). ``time = frame_index / 30`` s, ``source_frame`` the 0-based frame block index (the
unit of ``extra_labels.csv``). Frames without that body are dropped (as are all-zero ones).
Confidence from the joint trackingState: 2 tracked -> 1, 1 inferred -> 0.5, 0 not tracked -> 0.
The 25 Kinect v2 joints map to the 16 names (SpineBase = HIP_CENTER, SpineMid = SPINE,
SpineShoulder = SHOULDER_CENTER, Head, Shoulder/Elbow/Wrist, Hip/Knee/Ankle; Neck, hands,
feet, hand tips and thumbs are not used). Camera frame: +y up by default, rotated to +z.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjx_imitation.errors import InputFileError
from mjx_imitation.mocap.recording import Recording, default_up, finish, number_or_none, read_text
from mjx_imitation.skeleton import JOINT_NAMES

FRAME_RATE_HZ = 30.0

KINECT_V2_JOINTS: tuple[str, ...] = (
    "SpineBase",
    "SpineMid",
    "Neck",
    "Head",
    "ShoulderLeft",
    "ElbowLeft",
    "WristLeft",
    "HandLeft",
    "ShoulderRight",
    "ElbowRight",
    "WristRight",
    "HandRight",
    "HipLeft",
    "KneeLeft",
    "AnkleLeft",
    "FootLeft",
    "HipRight",
    "KneeRight",
    "AnkleRight",
    "FootRight",
    "SpineShoulder",
    "HandTipLeft",
    "ThumbLeft",
    "HandTipRight",
    "ThumbRight",
)
_V2_FOR_16 = {
    "HIP_CENTER": "SpineBase",
    "SPINE": "SpineMid",
    "SHOULDER_CENTER": "SpineShoulder",
    "HEAD": "Head",
    "SHOULDER_LEFT": "ShoulderLeft",
    "ELBOW_LEFT": "ElbowLeft",
    "WRIST_LEFT": "WristLeft",
    "SHOULDER_RIGHT": "ShoulderRight",
    "ELBOW_RIGHT": "ElbowRight",
    "WRIST_RIGHT": "WristRight",
    "HIP_LEFT": "HipLeft",
    "KNEE_LEFT": "KneeLeft",
    "ANKLE_LEFT": "AnkleLeft",
    "HIP_RIGHT": "HipRight",
    "KNEE_RIGHT": "KneeRight",
    "ANKLE_RIGHT": "AnkleRight",
}
KINECT_V2_TO_16 = tuple(KINECT_V2_JOINTS.index(_V2_FOR_16[n]) for n in JOINT_NAMES)
NUM_V2_JOINTS = 25
BODY_FIELDS = (
    "bodyID clippedEdges handLeftConfidence handLeftState handRightConfidence "
    "handRightState isRestricted leanX leanY trackingState"
)
JOINT_FIELDS = (
    "x y z depthX depthY colorX colorY orientationW orientationX orientationY "
    "orientationZ trackingState"
)
_STATE_CONFIDENCE = {0: 0.0, 1: 0.5, 2: 1.0}


class _Cursor:
    def __init__(self, path, lines):
        self.path = path
        self.lines = lines
        self.i = 0  # next 0-based line

    def next(self, expected: str) -> tuple[list[str], int]:
        while self.i < len(self.lines) and not self.lines[self.i].strip():
            self.i += 1
        if self.i >= len(self.lines):
            raise InputFileError(
                self.path,
                f"unexpected end of file: expected {expected}",
                len(self.lines) if self.lines else None,
            )
        self.i += 1
        return self.lines[self.i - 1].split(), self.i

    def rest(self) -> tuple[str, int] | None:
        for j in range(self.i, len(self.lines)):
            if self.lines[j].strip():
                return self.lines[j], j + 1
        return None


def _count(cur: _Cursor, expected: str) -> int:
    toks, ln = cur.next(expected)
    if len(toks) != 1:
        raise InputFileError(
            cur.path, f"expected {expected} (one integer), got {len(toks)} values", ln
        )
    try:
        v = int(toks[0])
    except ValueError:
        raise InputFileError(
            cur.path, f"expected {expected} (one integer), got {toks[0]!r}", ln
        ) from None
    if v < 0:
        raise InputFileError(cur.path, f"expected {expected} (a non-negative integer), got {v}", ln)
    return v


def _numbers(cur: _Cursor, n: int, what: str, fields: str) -> tuple[list[float], list[str], int]:
    toks, ln = cur.next(f"{n} numbers ({what})")
    if len(toks) != n:
        raise InputFileError(
            cur.path, f"expected {n} numbers ({what}: {fields}), got {len(toks)}", ln
        )
    out = []
    names = fields.split()
    for k, t in enumerate(toks):
        v = number_or_none(t)
        if v is None or not np.isfinite(v):
            raise InputFileError(
                cur.path, f"expected a number in column {k + 1} ({names[k]}), got {t!r}", ln
            )
        out.append(v)
    return out, toks, ln


def read(path, *, up_axis=None, body=None) -> Recording:
    """Read an NTU RGB+D ``.skeleton`` file. See the module docstring for the rules."""
    path = Path(path)
    up = default_up(up_axis, "y")
    text = read_text(path)
    if not text.strip():
        raise InputFileError(path, "empty file: expected the number of frames on line 1")
    cur = _Cursor(path, text.splitlines())
    n_frames = _count(cur, "the number of frames")
    bodies: dict[str, dict] = {}  # bodyID -> {"frames": [...], "joints": [...], "order": k}
    for f in range(n_frames):
        nb = _count(cur, f"the number of bodies of frame {f}")
        for _ in range(nb):
            _, toks, _ = _numbers(cur, 10, "body info", BODY_FIELDS)
            bid = toks[0]
            nj = _count(cur, "the joint count 25")
            if nj != NUM_V2_JOINTS:
                raise InputFileError(
                    path, f"expected the joint count {NUM_V2_JOINTS} (Kinect v2), got {nj}", cur.i
                )
            rows = [_numbers(cur, 12, "one joint", JOINT_FIELDS)[0] for _ in range(nj)]
            b = bodies.setdefault(bid, {"frames": [], "joints": [], "order": len(bodies)})
            if b["frames"] and b["frames"][-1] == f:
                continue  # the same body twice in one frame: keep the first
            b["frames"].append(f)
            b["joints"].append(rows)
    extra = cur.rest()
    if extra is not None:
        raise InputFileError(
            path,
            f"expected the end of the file after {n_frames} frames (line 1), "
            f"got {extra[0].strip()[:40]!r}",
            extra[1],
        )
    if not bodies:
        raise InputFileError(path, f"no tracked frame: none of the {n_frames} frames has a body")
    ordered = sorted(bodies, key=lambda k: bodies[k]["order"])
    if body is None:
        chosen = max(ordered, key=lambda k: (len(bodies[k]["frames"]), -bodies[k]["order"]))
    elif isinstance(body, str):
        if body not in bodies:
            raise InputFileError(
                path, f"no body with bodyID {body}; the file has {', '.join(ordered)}"
            )
        chosen = body
    else:
        if not 0 <= int(body) < len(ordered):
            raise InputFileError(
                path, f"no body number {body}: the file has {len(ordered)} bodies (0-based)"
            )
        chosen = ordered[int(body)]
    b = bodies[chosen]
    arr = np.asarray(b["joints"], dtype=np.float64)  # [T, 25, 12]
    sel = arr[:, list(KINECT_V2_TO_16), :]
    state = sel[..., 11]
    conf = np.zeros(state.shape)
    for s, c in _STATE_CONFIDENCE.items():
        conf[state == s] = c
    frames = np.asarray(b["frames"], dtype=np.int64)
    return finish(
        path,
        "ntu",
        time=frames / FRAME_RATE_HZ,
        joints=sel[..., :3],
        source_frame=frames,
        confidence=conf,
        up=up,
        metadata={
            "clock": "frame index / 30 Hz",
            "frame_rate_hz": FRAME_RATE_HZ,
            "units": "m",
            "source_joints": "Kinect v2 (25)",
            "frames_declared": n_frames,
            "frames_without_body": int(n_frames - len(frames)),
            "body_id": chosen,
            "bodies": {k: len(bodies[k]["frames"]) for k in ordered},
        },
    )
