"""BVH motion capture files: joint world positions by forward kinematics of the hierarchy.

Any channel layout is supported: each joint's CHANNELS may list position and rotation channels
in any order and any subset. Rotations are in degrees and are applied in the order listed, as
intrinsic rotations: ``CHANNELS 3 Zrotation Xrotation Yrotation`` gives R = Rz . Rx . Ry. A
position channel replaces the joint's OFFSET on its axis (the convention of Blender's importer,
and the one files like Bandai Namco's, whose per-joint position channels repeat the offsets,
need; for a root with a zero offset it equals "offset + channel"). Forward kinematics:
``R_world(j) = R_world(parent) . R_local(j)`` and ``p(j) = p(parent) + R_world(parent) . t(j)``,
with ``t(j)`` the offset/position of j in its parent's frame. End Sites carry no channels and
are not needed for the 16 joints. Frame 0 is the first line after ``Frame Time:`` and
``time = frame_index x Frame Time``.

Joint names: a map from BVH joint names to the 16 :data:`~mjx_imitation.skeleton.JOINT_NAMES`.
The defaults (:data:`DEFAULT_NAME_MAPS`, matched case-insensitively and ignoring a
``namespace:`` prefix) cover: the Kinect names themselves; the Bandai Namco Research
Motiondataset (``Hips, Spine, Neck, Head, UpperArm_L, LowerArm_L, Hand_L, UpperLeg_L,
LowerLeg_L, Foot_L``, ...); the CMU cgspeed/bvh11 conversion (``Hips, Chest, lowerneck, Head,
LeftShoulder, LeftElbow, LeftWrist, LeftHip, LeftKnee, LeftAnkle``, ...); and the other common
CMU/Mixamo naming (``Hips, Spine, Neck, Head, LeftArm, LeftForeArm, LeftHand, LeftUpLeg,
LeftLeg, LeftFoot``, ...). The first scheme whose 16 joints all exist in the file is used.
``name_map={"BvhName": "HEAD", ...}`` takes precedence; joints it does not cover come from the
defaults. The map used is in ``metadata['name_map']``.

Units: ``scale=`` metres per file unit, as a number or one of :data:`UNITS` ('m', 'cm', 'mm',
'inch', 'cmu' = 0.05644 m, the CMU database's 1/0.45 inch). Left as None it is detected from
the skeleton's size: the bone length along the tree from ANKLE_LEFT to HEAD (rest offsets, so
independent of the pose) is taken in each candidate unit and the unit that brings it closest
(in ratio) to 1.45 m, an adult's ankle-to-head joint length, wins. The Bandai files come out
in cm, the CMU file in CMU units. ``metadata['units']`` and ``metadata['scale_m_per_unit']``
say what was used.

Axes: BVH scenes are y-up by convention, so the default ``up_axis='y'`` rotates +y to +z (+90
degrees about x: (x, y, z) -> (x, -z, y)); a character facing +z (BVH's usual forward) then
faces -y with its left side still at +x, i.e. a rotation, not a mirror.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjx_imitation.errors import ConfigError, InputFileError
from mjx_imitation.mocap.recording import (
    Recording,
    default_up,
    finish,
    parse_table,
    read_text,
)
from mjx_imitation.skeleton import JOINT_NAMES

UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.05644}
REFERENCE_ANKLE_TO_HEAD_M = 1.45

_CHANNELS = {
    "xposition": ("pos", 0),
    "yposition": ("pos", 1),
    "zposition": ("pos", 2),
    "xrotation": ("rot", 0),
    "yrotation": ("rot", 1),
    "zrotation": ("rot", 2),
}


def _lr(left: dict[str, str]) -> dict[str, str]:
    """A scheme from its left-side entries plus the middle; the right side is derived."""
    out = dict(left)
    for k, v in left.items():
        if v.endswith("_LEFT"):
            rk = (
                k.replace("_L", "_R")
                if k.endswith("_L")
                else k.replace("Left", "Right").replace("lhand", "rhand")
            )
            out[rk] = v.replace("_LEFT", "_RIGHT")
    return out


DEFAULT_NAME_MAPS: dict[str, dict[str, str]] = {
    "kinect": {n: n for n in JOINT_NAMES},
    "bandai_namco": _lr(
        {
            "Hips": "HIP_CENTER",
            "Spine": "SPINE",
            "Neck": "SHOULDER_CENTER",
            "Head": "HEAD",
            "UpperArm_L": "SHOULDER_LEFT",
            "LowerArm_L": "ELBOW_LEFT",
            "Hand_L": "WRIST_LEFT",
            "UpperLeg_L": "HIP_LEFT",
            "LowerLeg_L": "KNEE_LEFT",
            "Foot_L": "ANKLE_LEFT",
        }
    ),
    "cmu": _lr(
        {
            "Hips": "HIP_CENTER",
            "Chest": "SPINE",
            "lowerneck": "SHOULDER_CENTER",
            "Head": "HEAD",
            "LeftShoulder": "SHOULDER_LEFT",
            "LeftElbow": "ELBOW_LEFT",
            "LeftWrist": "WRIST_LEFT",
            "LeftHip": "HIP_LEFT",
            "LeftKnee": "KNEE_LEFT",
            "LeftAnkle": "ANKLE_LEFT",
        }
    ),
    "cmu_mixamo": _lr(
        {
            "Hips": "HIP_CENTER",
            "Spine": "SPINE",
            "Neck": "SHOULDER_CENTER",
            "Head": "HEAD",
            "LeftArm": "SHOULDER_LEFT",
            "LeftForeArm": "ELBOW_LEFT",
            "LeftHand": "WRIST_LEFT",
            "LeftUpLeg": "HIP_LEFT",
            "LeftLeg": "KNEE_LEFT",
            "LeftFoot": "ANKLE_LEFT",
        }
    ),
}


def _norm(name: str) -> str:
    return name.rsplit(":", 1)[-1].strip().lower()


@dataclass
class BvhJoint:
    name: str
    parent: int  # -1 for a root
    offset: np.ndarray  # [3], file units
    channels: list[str]  # lower-case channel names, as listed
    first_channel: int  # column of the first channel in a motion line
    line: int  # 1-based line of the ROOT/JOINT keyword
    end_sites: list[np.ndarray] = field(default_factory=list)


@dataclass
class BvhFile:
    """A parsed BVH file: hierarchy, frame time and the raw motion table."""

    path: str
    joints: list[BvhJoint]
    frame_time: float
    motion: np.ndarray  # [F, C]
    frames_line: int

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def num_channels(self) -> int:
        return sum(len(j.channels) for j in self.joints)

    def world_positions(self, motion: np.ndarray | None = None) -> np.ndarray:
        """[F, J, 3] world positions of every joint (file units and axes) by forward kinematics."""
        m = self.motion if motion is None else np.asarray(motion, dtype=np.float64)
        f = m.shape[0]
        nj = len(self.joints)
        pos = np.zeros((f, nj, 3))
        rot = np.zeros((f, nj, 3, 3))
        for j, jt in enumerate(self.joints):
            t = np.broadcast_to(jt.offset, (f, 3)).copy()
            r = np.broadcast_to(np.eye(3), (f, 3, 3))
            for k, ch in enumerate(jt.channels):
                kind, axis = _CHANNELS[ch]
                col = m[:, jt.first_channel + k]
                if kind == "pos":
                    t[:, axis] = col
                else:
                    r = r @ _axis_rotation(axis, np.deg2rad(col))
            if jt.parent < 0:
                pos[:, j] = t
                rot[:, j] = r
            else:
                pr = rot[:, jt.parent]
                pos[:, j] = pos[:, jt.parent] + np.einsum("fij,fj->fi", pr, t)
                rot[:, j] = pr @ r
        return pos

    def chain_length(self, a: int, b: int) -> float:
        """Sum of offset lengths along the tree path between joints a and b (file units)."""

        def ancestors(j):
            out = []
            while j >= 0:
                out.append(j)
                j = self.joints[j].parent
            return out

        pa, pb = ancestors(a), ancestors(b)
        common = next((j for j in pa if j in set(pb)), None)
        if common is None:
            return float("nan")
        total = 0.0
        for path in (pa, pb):
            for j in path:
                if j == common:
                    break
                total += float(np.linalg.norm(self.joints[j].offset))
        return total


def _axis_rotation(axis: int, ang: np.ndarray) -> np.ndarray:
    c, s = np.cos(ang), np.sin(ang)
    o, z = np.ones_like(ang), np.zeros_like(ang)
    if axis == 0:
        m = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == 1:
        m = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        m = [[c, -s, z], [s, c, z], [z, z, o]]
    return np.moveaxis(np.asarray(m), (0, 1), (-2, -1))


_TOKEN = re.compile(r"[{}]|[^\s{}]+")


class _Tokens:
    def __init__(self, path, lines, end):
        self.path = path
        self.toks: list[tuple[str, int]] = []
        self.line_toks: dict[int, list[str]] = {}
        for i in range(end):
            lt = _TOKEN.findall(lines[i])
            self.line_toks[i + 1] = lt
            self.toks.extend((t, i + 1) for t in lt)
        self.k = 0
        self.end_line = end + 1

    def peek(self) -> tuple[str, int]:
        if self.k < len(self.toks):
            return self.toks[self.k]
        return ("", self.end_line)

    def take(self, expected: str) -> tuple[str, int]:
        tok, ln = self.peek()
        if not tok:
            raise InputFileError(
                self.path, f"unexpected end of the hierarchy: expected {expected}", ln
            )
        self.k += 1
        return tok, ln

    def expect(self, word: str, context: str = "") -> int:
        tok, ln = self.take(f"'{word}'{context}")
        if tok.lower() != word.lower():
            raise InputFileError(self.path, f"expected '{word}'{context}, got {tok!r}", ln)
        return ln

    def number(self, what: str) -> float:
        tok, ln = self.take(what)
        try:
            v = float(tok)
        except ValueError:
            v = None
        if v is None or not np.isfinite(v):
            raise InputFileError(self.path, f"expected {what}, got {tok!r}", ln)
        return v


def _parse_joint(tk: _Tokens, joints: list[BvhJoint], parent: int, keyword_line: int, ncol: list):
    # The name is every non-brace token after the keyword on the same line.
    name_toks = []
    while True:
        tok, ln = tk.peek()
        if ln != keyword_line or tok in ("{", "}") or not tok:
            break
        name_toks.append(tok)
        tk.k += 1
    if not name_toks:
        raise InputFileError(tk.path, "expected a joint name after ROOT/JOINT", keyword_line)
    name = " ".join(name_toks)
    tk.expect("{", f" after joint {name}")
    tk.expect("OFFSET", f" in joint {name}")
    off = np.array([tk.number(f"3 numbers after OFFSET of joint {name}") for _ in range(3)])
    channels: list[str] = []
    tok, ln = tk.peek()
    if tok.upper() == "CHANNELS":
        tk.k += 1
        n = tk.number(f"the channel count after CHANNELS of joint {name}")
        if n != int(n) or n < 0:
            raise InputFileError(
                tk.path, f"expected a whole channel count after CHANNELS, got {n:g}", ln
            )
        for _ in range(int(n)):
            ch, cl = tk.take(f"{int(n)} channel names for joint {name}")
            if ch.lower() not in _CHANNELS:
                raise InputFileError(
                    tk.path,
                    f"unknown channel {ch!r} of joint {name}: expected Xposition, Yposition, "
                    "Zposition, Xrotation, Yrotation or Zrotation",
                    cl,
                )
            channels.append(ch.lower())
    me = len(joints)
    joints.append(BvhJoint(name, parent, off, channels, ncol[0], keyword_line))
    ncol[0] += len(channels)
    while True:
        tok, ln = tk.take(f"'}}' closing joint {name}")
        up = tok.upper()
        if tok == "}":
            return
        if up == "JOINT":
            _parse_joint(tk, joints, me, ln, ncol)
        elif up == "END":
            tk.expect("Site", " after End")
            tk.expect("{", " after End Site")
            tk.expect("OFFSET", " in End Site")
            es = np.array(
                [tk.number(f"3 numbers after OFFSET of End Site of {name}") for _ in range(3)]
            )
            joints[me].end_sites.append(es)
            tk.expect("}", " closing End Site")
        else:
            raise InputFileError(
                tk.path, f"expected JOINT, End Site or '}}' in joint {name}, got {tok!r}", ln
            )


def parse(path) -> BvhFile:
    """Parse a BVH file (hierarchy and motion table); InputFileError on malformed input."""
    path = Path(path)
    text = read_text(path)
    lines = text.splitlines()
    if not text.strip():
        raise InputFileError(path, "empty file: expected 'HIERARCHY' on line 1")
    motion_line = next((i for i, ln in enumerate(lines) if ln.strip().upper() == "MOTION"), None)
    if motion_line is None:
        raise InputFileError(path, "expected a 'MOTION' line after the hierarchy, found none")
    tk = _Tokens(path, lines, motion_line)
    tk.expect("HIERARCHY", " at the start of the file")
    joints: list[BvhJoint] = []
    ncol = [0]
    while True:
        tok, ln = tk.peek()
        if not tok:
            break
        if tok.upper() != "ROOT":
            raise InputFileError(path, f"expected ROOT, got {tok!r}", ln)
        tk.k += 1
        _parse_joint(tk, joints, -1, ln, ncol)
    if not joints:
        raise InputFileError(path, "expected ROOT after HIERARCHY, got 'MOTION'", motion_line + 1)
    # MOTION header: "Frames: N" and "Frame Time: dt" on the next non-blank lines.
    i = motion_line + 1

    def next_line(expected):
        nonlocal i
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines):
            raise InputFileError(path, f"unexpected end of file: expected {expected}", len(lines))
        i += 1
        return lines[i - 1], i

    ln_text, frames_line = next_line("'Frames: <count>'")
    m = re.fullmatch(r"\s*Frames\s*:\s*(\S+)\s*", ln_text, flags=re.I)
    if not m or not re.fullmatch(r"\d+", m.group(1)):
        raise InputFileError(
            path, f"expected 'Frames: <count>', got {ln_text.strip()[:40]!r}", frames_line
        )
    n_frames = int(m.group(1))
    ln_text, ft_line = next_line("'Frame Time: <seconds>'")
    m = re.fullmatch(r"\s*Frame\s+Time\s*:\s*(\S+)\s*", ln_text, flags=re.I)
    try:
        frame_time = float(m.group(1)) if m else None
    except ValueError:
        frame_time = None
    if frame_time is None or not np.isfinite(frame_time) or frame_time <= 0:
        raise InputFileError(
            path,
            "expected 'Frame Time: <seconds>' with a positive number, "
            f"got {ln_text.strip()[:40]!r}",
            ft_line,
        )
    nch = ncol[0]
    names = [(j.name, ch) for j in joints for ch in j.channels]
    values, linenos = parse_table(
        path,
        lines[i:],
        nch,
        f"the channels of {len(joints)} joints",
        first_line=i + 1,
        column_names=lambda k: f"{names[k][0]} {names[k][1].capitalize()}" if k < nch else "?",
    )
    if values.shape[0] != n_frames:
        raise InputFileError(
            path,
            f"expected {n_frames} frame lines (Frames: {n_frames}), got {values.shape[0]}"
            + (" (file truncated?)" if values.shape[0] < n_frames else ""),
            frames_line,
        )
    if n_frames == 0:
        raise InputFileError(path, "no tracked frame: 'Frames: 0'", frames_line)
    return BvhFile(str(path), joints, frame_time, values.reshape(n_frames, nch), frames_line)


def _resolve_names(bvh: BvhFile, name_map) -> tuple[dict[str, int], str]:
    by_norm: dict[str, int] = {}
    for k, j in enumerate(bvh.joints):
        by_norm.setdefault(_norm(j.name), k)
    chosen: dict[str, int] = {}
    source = []
    if name_map:
        for bname, target in name_map.items():
            if target not in JOINT_NAMES:
                raise ConfigError(
                    f"bvh_name_map maps {bname!r} to {target!r}, which is not one of the 16 joint "
                    f"names: {', '.join(JOINT_NAMES)}"
                )
            k = by_norm.get(_norm(bname))
            if k is not None and target not in chosen:
                chosen[target] = k
        source.append("bvh_name_map")
    missing = [n for n in JOINT_NAMES if n not in chosen]
    if missing:
        best, best_found = None, -1
        for scheme, mp in DEFAULT_NAME_MAPS.items():
            inv = {v: _norm(k) for k, v in mp.items()}
            found = {n: by_norm[inv[n]] for n in missing if inv.get(n) in by_norm}
            if len(found) == len(missing):
                chosen.update(found)
                source.append(scheme)
                missing = []
                break
            if len(found) > best_found:
                best, best_found = (scheme, found), len(found)
        if missing:
            scheme, found = best
            lacking = [n for n in missing if n not in found]
            raise InputFileError(
                bvh.path,
                f"no BVH joint for {', '.join(lacking)} (closest default name scheme: {scheme}); "
                f"the file's joints are {', '.join(bvh.names)}; pass bvh_name_map="
                "{'<BVH joint>': '<one of the 16 names>', ...}",
            )
    return chosen, "+".join(source)


def _scale(bvh: BvhFile, idx: dict[str, int], scale) -> tuple[float, str, str]:
    if scale is not None:
        if isinstance(scale, str):
            if scale.lower() not in UNITS:
                raise ConfigError(
                    f"unknown BVH unit {scale!r}: expected one of {', '.join(UNITS)} "
                    "or a number of metres per unit"
                )
            return UNITS[scale.lower()], scale.lower(), "given"
        s = float(scale)
        if not np.isfinite(s) or s <= 0:
            raise ConfigError(
                f"BVH scale must be a positive number of metres per unit, got {scale!r}"
            )
        return s, f"{s:g} m/unit", "given"
    length = bvh.chain_length(idx["ANKLE_LEFT"], idx["HEAD"])
    if not np.isfinite(length) or length <= 0:
        return 1.0, "m", "assumed (skeleton size unknown)"
    best = min(UNITS, key=lambda u: abs(np.log(length * UNITS[u] / REFERENCE_ANKLE_TO_HEAD_M)))
    return UNITS[best], best, f"detected (ankle-to-head bone length {length:.4g} units)"


def read(path, *, up_axis=None, name_map=None, scale=None) -> Recording:
    """Read a BVH file into the 16 joints. See the module docstring for names, units and axes."""
    path = Path(path)
    up = default_up(up_axis, "y")
    bvh = parse(path)
    idx, scheme = _resolve_names(bvh, name_map)
    s, unit, how = _scale(bvh, idx, scale)
    pos = bvh.world_positions()
    sel = pos[:, [idx[n] for n in JOINT_NAMES], :] * s
    frames = np.arange(pos.shape[0])
    return finish(
        path,
        "bvh",
        time=frames * bvh.frame_time,
        joints=sel,
        source_frame=frames,
        confidence=None,
        up=up,
        metadata={
            "clock": "frame index x Frame Time",
            "frame_time_s": bvh.frame_time,
            "frame_rate_hz": 1.0 / bvh.frame_time,
            "units": unit,
            "scale_m_per_unit": s,
            "units_how": how,
            "name_scheme": scheme,
            "name_map": {bvh.joints[idx[n]].name: n for n in JOINT_NAMES},
            "bvh_joints": bvh.names,
        },
    )
