"""The :class:`Recording` every reader returns, and the helpers the readers share.

A recording is a sequence of the 16 joints of :data:`mjx_imitation.skeleton.JOINT_NAMES` in
metres, in a right-handed world frame whose +z axis is vertical (up). Readers convert from the
file's own frame (a Kinect camera frame with +y up, a y-up BVH scene, ...) by the rotation that
takes the configured up axis to +z; a rotation never mirrors the person, so a joint named LEFT
stays on the person's left.

Time stays on the file's own clock (not shifted to start at 0) so that a frame can always be
traced back to the file and to label files that count frames of the source.

Everything here is plain numpy; nothing needs JAX.
"""

from __future__ import annotations

import io
import re
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mjx_imitation.errors import ConfigError, InputFileError, InputWarning
from mjx_imitation.mocap import plausibility
from mjx_imitation.skeleton import JOINT_INDEX, MIRROR_JOINT, NUM_JOINTS

__all__ = [
    "Recording",
    "up_rotation",
    "robot_frame_np",
]


# --------------------------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------------------------

_AXES = {"x": 0, "y": 1, "z": 2}


def _parse_up(up) -> np.ndarray:
    """A unit vector from 'x', '+y', '-z', ... or any 3-vector (a tilted camera's up)."""
    if isinstance(up, str):
        m = re.fullmatch(r"\s*([+-]?)\s*([xyzXYZ])\s*", up)
        if not m:
            raise ConfigError(
                f"unknown up axis {up!r}: expected one of x, y, z, +x, +y, +z, -x, -y, -z "
                "or a 3-vector"
            )
        v = np.zeros(3)
        v[_AXES[m.group(2).lower()]] = -1.0 if m.group(1) == "-" else 1.0
        return v
    v = np.asarray(up, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-12:
        raise ConfigError(f"unknown up axis {up!r}: expected an axis name or a non-zero 3-vector")
    return v / np.linalg.norm(v)


def up_axis_name(up) -> str:
    """A printable name of an up axis ('+y', '-z', or the vector)."""
    v = _parse_up(up)
    for name, i in _AXES.items():
        if abs(abs(v[i]) - 1.0) < 1e-12:
            return ("-" if v[i] < 0 else "+") + name
    return "[" + ", ".join(f"{c:.6g}" for c in v) + "]"


def up_rotation(up) -> np.ndarray:
    """The proper rotation (det +1) of least angle that takes the ``up`` axis to +z.

    ``up`` is 'y', '+y', '-z', ... or a 3-vector. World = ``R @ p``. For +y this is +90 degrees
    about x: (x, y, z) -> (x, -z, y). For -z (exactly opposite) it is 180 degrees about x.
    """
    u = _parse_up(up)
    z = np.array([0.0, 0.0, 1.0])
    c = float(u @ z)
    if c > 1.0 - 1e-15:
        return np.eye(3)
    if c < -1.0 + 1e-15:
        return np.diag([1.0, -1.0, -1.0])
    axis = np.cross(u, z)
    s = np.linalg.norm(axis)
    k = axis / s
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)


def robot_frame_np(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """numpy twin of :func:`mjx_imitation.skeleton.robot_frame`: (origin [..., 3], axes as rows
    [..., 3, 3]), for z-up joints [..., 16, 3]."""
    joints = np.asarray(joints, dtype=np.float64)
    hl = joints[..., JOINT_INDEX["HIP_LEFT"], :]
    hr = joints[..., JOINT_INDEX["HIP_RIGHT"], :]
    origin = 0.5 * (hl + hr)
    across = (hr - hl) * np.array([1.0, 1.0, 0.0])
    n = np.linalg.norm(across, axis=-1, keepdims=True)
    x = across / np.maximum(n, 1e-9)
    z = np.broadcast_to(np.array([0.0, 0.0, 1.0]), x.shape)
    y = np.cross(z, x)
    return origin, np.stack([x, y, z], axis=-2)


# --------------------------------------------------------------------------------------------
# Recording
# --------------------------------------------------------------------------------------------


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Recording:
    """One recording of the 16 joints, z up, metres, on the file's own clock.

    Attributes:
      path: the file it was read from (str).
      format: the reader that produced it ('utkinect', 'msr3d', 'msrc12', 'ntu', 'bvh', 'native').
      time: [T] seconds on the file's own clock, strictly increasing, not shifted (UTKinect:
        frame number / 30; MSRC-12: timestamp in microseconds / 1e6; MSR Action3D: frame index /
        15; NTU: frame index / 30; BVH: frame index x Frame Time; native: the time column).
        After :meth:`resample`, the regular grid (still on the file's clock).
      joints: [T, 16, 3] positions in metres, right-handed world frame with +z up, ordered as
        :data:`~mjx_imitation.skeleton.JOINT_NAMES`.
      source_frame: [T] int, the frame of the source file each row came from, in the unit the
        dataset's label files use (UTKinect: the frame number of column 1; MSRC-12, MSR Action3D,
        NTU, BVH, native: the 0-based frame/row index in the file, counting dropped frames).
        After :meth:`resample`: the source frame nearest in time to each resampled row.
      confidence: [T, 16] in [0, 1]: 1 tracked, lower for inferred or low-confidence joints
        where the format records it (NTU trackingState 1 -> 0.5, 0 -> 0; MSR Action3D's 4th
        column as is), 0 for a joint stored as exactly (0, 0, 0); 1 elsewhere.
      metadata: dict of what the reader knew or decided (up axis, units, dropped frames, ...).
      source_time: [T] the time of the source frame in ``source_frame`` (equal to ``time`` for a
        recording straight from a file; after :meth:`resample`, the nearest source frame's time).
    """

    path: str
    format: str
    time: np.ndarray
    joints: np.ndarray
    source_frame: np.ndarray
    confidence: np.ndarray
    metadata: dict[str, Any] = field(default_factory=dict)
    source_time: np.ndarray | None = None

    def __post_init__(self):
        time = np.asarray(self.time, dtype=np.float64).reshape(-1)
        t = time.shape[0]
        joints = np.asarray(self.joints, dtype=np.float64)
        if joints.shape != (t, NUM_JOINTS, 3):
            raise ValueError(f"joints must have shape ({t}, {NUM_JOINTS}, 3), got {joints.shape}")
        sf = np.asarray(self.source_frame).astype(np.int64).reshape(-1)
        if sf.shape != (t,):
            raise ValueError(f"source_frame must have shape ({t},), got {sf.shape}")
        conf = np.asarray(self.confidence, dtype=np.float64)
        if conf.shape != (t, NUM_JOINTS):
            raise ValueError(f"confidence must have shape ({t}, {NUM_JOINTS}), got {conf.shape}")
        st = time if self.source_time is None else np.asarray(self.source_time, np.float64)
        if st.shape != (t,):
            raise ValueError(f"source_time must have shape ({t},), got {st.shape}")
        object.__setattr__(self, "path", str(self.path))
        object.__setattr__(self, "time", _frozen(time))
        object.__setattr__(self, "joints", _frozen(joints))
        object.__setattr__(self, "source_frame", _frozen(sf))
        object.__setattr__(self, "confidence", _frozen(conf))
        object.__setattr__(self, "source_time", _frozen(st.copy() if st is time else st))
        object.__setattr__(self, "metadata", dict(self.metadata))

    # -- basic properties -----------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.time.shape[0])

    @property
    def num_frames(self) -> int:
        return len(self)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame (0 for a single frame)."""
        return float(self.time[-1] - self.time[0]) if len(self) else 0.0

    @property
    def rate_hz(self) -> float:
        """The median sampling rate (1 / median time step); 0 for a single frame."""
        if len(self) < 2:
            return 0.0
        return float(1.0 / np.median(np.diff(self.time)))

    def joint(self, name: str) -> np.ndarray:
        """[T, 3] positions of one joint by name."""
        return self.joints[:, JOINT_INDEX[name], :]

    # -- what the reader dropped or doubted (counts kept in metadata) --------------------------
    @property
    def clock_jumps(self) -> int:
        """How many times the file's clock jumps back (the frames before an earlier frame's time
        were dropped: ``metadata['dropped_out_of_order']``)."""
        return int(self.metadata.get("clock_jumps", 0))

    @property
    def dropped_frames(self) -> int:
        """Frames of the file not in the recording: untracked, repeated or out-of-order times."""
        m = self.metadata
        return sum(int(m.get(k, 0)) for k in ("dropped_untracked", "dropped_repeated", "dropped_out_of_order"))

    @property
    def implausible_frames(self) -> int:
        """Frames no person on their feet makes: upside down, lying, collapsed
        (:mod:`mjx_imitation.mocap.plausibility`; per kind in ``metadata['implausible']``)."""
        return int(self.metadata.get("implausible", {}).get("implausible_frames", 0))

    # -- selection ------------------------------------------------------------------------
    def take(self, rows) -> "Recording":
        """The recording restricted to ``rows`` (an index array, mask or slice) of this one."""
        idx = np.arange(len(self))[rows]
        return replace(
            self,
            time=self.time[idx],
            joints=self.joints[idx],
            source_frame=self.source_frame[idx],
            confidence=self.confidence[idx],
            source_time=self.source_time[idx],
        )

    def between_source_frames(self, start: int, end: int) -> "Recording":
        """Rows with ``start <= source_frame <= end`` (label files give such inclusive ranges)."""
        return self.take((self.source_frame >= start) & (self.source_frame <= end))

    # -- resampling -----------------------------------------------------------------------
    def resample(self, rate_hz: float, start: int = 0, stop: int | None = None) -> "Recording":
        """A regularly sampled copy: ``time = time[0] + k / rate_hz`` up to the last frame.

        Joints and confidence are interpolated linearly between the two source frames around
        each new time (across gaps too: see ``metadata['max_source_gap_s']``). The map back to
        the source is kept: ``source_frame`` and ``source_time`` are those of the source frame
        nearest in time, and ``metadata['resample_nearest_row']`` is that frame's row in this
        (unresampled) recording. ``start``, ``stop``: only the frames k = start..stop-1 of that
        grid (default: all), each computed as in the whole grid.
        """
        rate_hz = float(rate_hz)
        if not np.isfinite(rate_hz) or rate_hz <= 0:
            raise ConfigError(f"resample rate must be a positive number of Hz, got {rate_hz}")
        t_src = self.time
        n = len(self)
        if n == 0:
            raise ValueError("cannot resample an empty recording")
        steps = int(np.floor((t_src[-1] - t_src[0]) * rate_hz + 1e-9))
        t_new = t_src[0] + np.arange(start, steps + 1 if stop is None else stop) / rate_hz
        if n == 1:
            lo = np.zeros(t_new.shape, dtype=np.int64)
            w = np.zeros(t_new.shape)
            hi = lo
        else:
            lo = np.clip(np.searchsorted(t_src, t_new, side="right") - 1, 0, n - 2)
            hi = lo + 1
            w = np.clip((t_new - t_src[lo]) / (t_src[hi] - t_src[lo]), 0.0, 1.0)
        joints = (1.0 - w)[:, None, None] * self.joints[lo] + w[:, None, None] * self.joints[hi]
        conf = (1.0 - w)[:, None] * self.confidence[lo] + w[:, None] * self.confidence[hi]
        nearest = np.where(w <= 0.5, lo, hi)
        meta = dict(self.metadata)
        meta["resampled_hz"] = rate_hz
        meta["resample_nearest_row"] = nearest
        meta["max_source_gap_s"] = float(np.max(np.diff(t_src))) if n > 1 else 0.0
        return replace(
            self,
            time=t_new,
            joints=joints,
            confidence=conf,
            source_frame=self.source_frame[nearest],
            source_time=self.source_time[nearest],
            metadata=meta,
        )

    # -- mirroring ------------------------------------------------------------------------
    def mirrored(self) -> "Recording":
        """The left/right mirror image (a right-hand wave becomes a left-hand wave).

        In each frame's hip frame (:func:`mjx_imitation.skeleton.robot_frame`) x is negated and
        the LEFT and RIGHT joints are swapped (as :func:`mjx_imitation.skeleton.mirror_joints`),
        then the result goes back to the world frame with the same origin and rotation, so the
        path through the room and the heading stay. Mirroring twice gives the original back.
        """
        origin, rot = robot_frame_np(self.joints)
        local = np.einsum("tij,tkj->tki", rot, self.joints - origin[:, None, :])
        local = local * np.array([-1.0, 1.0, 1.0])
        local = local[:, list(MIRROR_JOINT), :]
        world = np.einsum("tji,tkj->tki", rot, local) + origin[:, None, :]
        meta = dict(self.metadata)
        meta["mirrored"] = not bool(meta.get("mirrored", False))
        return replace(
            self,
            joints=world,
            confidence=self.confidence[:, list(MIRROR_JOINT)],
            metadata=meta,
        )


# --------------------------------------------------------------------------------------------
# Shared reader helpers (private to the package)
# --------------------------------------------------------------------------------------------


def read_text(path) -> str:
    """The file as text (UTF-8, BOM removed); InputFileError if unreadable or not text."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputFileError(path, f"cannot read the file: {e.strerror or e}") from None
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise InputFileError(
            path, f"expected a text file, got the non-text byte 0x{data[e.start]:02x}", where=line
        ) from None


def number_or_none(tok: str) -> float | None:
    """``float(tok)``, or None where the text is not a number (the readers' error paths say which
    column was not a number, or not a finite one)."""
    try:
        return float(tok)
    except ValueError:
        return None


def _describe_token(tok: str) -> str:
    return repr(tok if len(tok) <= 40 else tok[:37] + "...")


def parse_table(
    path,
    lines: Sequence[str],
    ncols: int,
    what: str,
    *,
    first_line: int = 1,
    column_names=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Parse whitespace-separated rows of exactly ``ncols`` finite numbers.

    Blank lines are skipped. Returns (values [N, ncols] float64, 1-based line numbers [N]).
    Raises InputFileError at the first bad line: "expected {ncols} numbers ({what}), got {n}",
    or "expected a number in column k (name), got 'text'".
    """
    linenos = [i + first_line for i, ln in enumerate(lines) if ln.strip()]
    if not linenos:
        return np.zeros((0, ncols)), np.zeros(0, dtype=np.int64)
    text = "\n".join(lines)
    values = None
    try:
        values = np.loadtxt(io.StringIO(text), dtype=np.float64, comments=None, ndmin=2)
    except ValueError:
        values = None
    if values is None or values.shape != (len(linenos), ncols) or not np.all(np.isfinite(values)):
        _locate_table_error(path, lines, ncols, what, first_line, column_names)
        # Not reached unless numpy's parser refused something that float() accepts.
        rows = [ln.split() for ln in lines if ln.strip()]
        values = np.array(rows, dtype=np.float64)
    return values, np.asarray(linenos, dtype=np.int64)


def _locate_table_error(path, lines, ncols, what, first_line, column_names):
    for i, ln in enumerate(lines):
        toks = ln.split()
        if not toks:
            continue
        lineno = i + first_line
        if len(toks) != ncols:
            raise InputFileError(
                path, f"expected {ncols} numbers ({what}), got {len(toks)}", lineno
            )
        for k, tok in enumerate(toks):
            v = number_or_none(tok)
            if v is None or not np.isfinite(v):
                name = f" ({column_names(k)})" if column_names is not None else ""
                kind = "a number" if v is None else "a finite number"
                raise InputFileError(
                    path,
                    f"expected {kind} in column {k + 1}{name}, got {_describe_token(tok)}",
                    lineno,
                )


def read_table_file(
    path,
    up_axis,
    ncols: int,
    what: str,
    *,
    column_names=None,
    empty: str | None = None,
) -> tuple[Path, Any, np.ndarray, np.ndarray]:
    """The start of a reader of a table of numbers: the up axis, then the file's rows.

    The up axis (the caller's ``up_axis``, else 'y', the Kinect camera's up) is validated before
    the file is read, so a bad option is reported before a bad file. Returns (path, up axis,
    values [N, ncols] float64, 1-based line numbers [N]) as :func:`parse_table`, with N > 0:
    a file without rows raises InputFileError with ``empty`` (default: "empty file: expected
    lines of {ncols} numbers ({what})").
    """
    path = Path(path)
    up = default_up(up_axis, "y")
    lines = read_text(path).splitlines()
    values, linenos = parse_table(path, lines, ncols, what, column_names=column_names)
    if values.shape[0] == 0:
        raise InputFileError(
            path, empty or f"empty file: expected lines of {ncols} numbers ({what})"
        )
    return path, up, values, linenos


def kinect_column_name(first: str, joint_names: Sequence[str], per_joint: Sequence[str]):
    """Column namer for error messages: column 0 is ``first``, then joints x ``per_joint``."""

    def name(k: int) -> str:
        if k == 0:
            return first
        j, c = divmod(k - 1, len(per_joint))
        if j < len(joint_names):
            return f"{joint_names[j]} {per_joint[c]}"
        return "?"

    return name


def finish(
    path,
    fmt: str,
    *,
    time: np.ndarray,
    joints: np.ndarray,
    source_frame: np.ndarray,
    confidence: np.ndarray | None,
    up,
    lines: np.ndarray | None = None,
    metadata: dict | None = None,
    untracked_mask: np.ndarray | None = None,
) -> Recording:
    """Common clean-up of a reader's raw frames, then the Recording.

    ``joints`` [N, 16, 3] are in the file's frame (already in metres). Frames are dropped when
    untracked (every joint exactly 0, every confidence 0, or ``untracked_mask``), when their time
    repeats an earlier kept frame's (the first is kept) or goes backwards (counted in
    ``metadata['clock_jumps']`` and reported by an InputWarning). Raises InputFileError if no
    frame is left. Joints stored as exactly (0, 0, 0) get confidence 0. Then the rotation taking
    ``up`` to +z is applied, and frames no person on their feet makes are counted
    (``metadata['implausible']``, :mod:`mjx_imitation.mocap.plausibility`; an InputWarning when
    more than 5% of them are).
    """
    n = joints.shape[0]
    meta = dict(metadata or {})
    meta["frames_in_file"] = int(n)
    if confidence is None:
        confidence = np.ones((n, NUM_JOINTS))
    confidence = np.array(confidence, dtype=np.float64)
    zero_joint = np.all(joints == 0.0, axis=-1)
    confidence[zero_joint] = 0.0
    untracked = zero_joint.all(axis=1) | np.all(confidence <= 0.0, axis=1)
    if untracked_mask is not None:
        untracked |= untracked_mask
    keep = ~untracked
    meta["dropped_untracked"] = int(untracked.sum())
    if not keep.any():
        if n == 0:
            raise InputFileError(path, "no frames: the file holds no data")
        raise InputFileError(
            path,
            f"no tracked frame: all {n} frames are untracked (every joint at 0 or confidence 0)",
        )
    # Repeated or backward times: keep the first frame of each time, in file order.
    idx = np.flatnonzero(keep)
    t = time[idx]
    running_max = np.maximum.accumulate(t)
    later = np.empty(len(idx), dtype=bool)
    later[0] = True
    later[1:] = t[1:] > running_max[:-1]
    repeated = np.zeros(len(idx), dtype=bool)
    repeated[1:] = t[1:] == running_max[:-1]
    meta["dropped_repeated"] = int(repeated.sum())
    meta["dropped_out_of_order"] = int((~later & ~repeated).sum())
    meta["clock_jumps"] = int(np.sum(t[1:] < t[:-1]))
    if lines is not None and meta["dropped_repeated"]:
        meta["first_repeated_line"] = int(np.asarray(lines)[idx[repeated][0]])
    if meta["dropped_out_of_order"]:
        warnings.warn(InputWarning(
            f"{path}: the clock jumps back {_times(meta['clock_jumps'])}: {meta['dropped_out_of_order']} of "
            f"{n} frames lie before an earlier frame's time and were dropped"), stacklevel=3)
    idx = idx[later]
    # A long recording is several hundred MB of joints: no copy where every row is kept, no
    # product with the identity (a z-up file): the same values either way.
    every = len(idx) == n
    rot = up_rotation(up)
    kept = joints if every else joints[idx]
    world = kept if np.array_equal(rot, np.eye(3)) else np.einsum("ij,tkj->tki", rot, kept)
    meta["up_axis"] = up_axis_name(up)
    kept_confidence = np.clip(confidence, 0.0, 1.0, out=confidence) if every else \
        np.clip(confidence[idx], 0.0, 1.0)
    meta["implausible"] = plausibility.count_implausible(world, kept_confidence)
    if plausibility.worth_a_warning(meta["implausible"], len(idx)):
        warnings.warn(InputWarning(f"{path}: " + plausibility.describe(meta["implausible"], len(idx))),
                      stacklevel=3)
    return Recording(
        path=str(path),
        format=fmt,
        time=time if every else time[idx],
        joints=world,
        source_frame=np.asarray(source_frame) if every else np.asarray(source_frame)[idx],
        confidence=kept_confidence,
        metadata=meta,
    )


def _times(n: int) -> str:
    return "once" if n == 1 else f"{n} times"


def default_up(up_axis, default):
    """The up axis to use: the caller's, else the format's default; validated."""
    up = default if up_axis is None else up_axis
    _parse_up(up)
    return up
