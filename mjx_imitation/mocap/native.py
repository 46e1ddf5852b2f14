"""The native recording format: the 16 joints in metres, written by any sensor pipeline.

CSV (``.csv``, UTF-8 text)::

    # any comment line starts with '#'
    # up: z
    time,HIP_CENTER_x,HIP_CENTER_y,HIP_CENTER_z,SPINE_x,SPINE_y,SPINE_z,...,ANKLE_RIGHT_z
    0.000,0.01,0.00,0.95,...
    0.033,...

- The header row is exactly ``time`` then ``<JOINT>_x,<JOINT>_y,<JOINT>_z`` for the 16 joints in
  :data:`~mjx_imitation.skeleton.JOINT_NAMES` order (49 columns); every data row has 49
  comma-separated numbers (spaces around them are allowed).
- ``time`` is in seconds on any clock (it is kept as is, not shifted); rows should be in time
  order; a row that repeats an earlier time is dropped (the first is kept).
- Positions are in metres, in a right-handed frame. The optional comment ``# up: z`` (or ``y``,
  ``-y``, ``x``, ...) names the vertical axis; the default is z. Other axes are rotated to +z
  (least-angle proper rotation) when read.
- Lines starting with ``#`` are comments, anywhere in the file; blank lines are ignored.
- A row whose 48 coordinates are all exactly 0 means "not tracked" and is dropped.

NPZ (``.npz``, ``numpy.savez``): arrays ``time`` [T] (s), ``joints`` [T, 16, 3] (m, same
order) and optionally ``up`` (a string, default 'z') and ``confidence`` [T, 16] in 0..1.

:func:`write_native` writes either, chosen by the file suffix. ``source_frame`` on reading is the
0-based data row (CSV) or array index (NPZ).
"""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import numpy as np

from mjx_imitation.errors import InputFileError
from mjx_imitation.mocap.recording import (Recording, _parse_up, default_up, finish, number_or_none,
                                           read_text)
from mjx_imitation.skeleton import JOINT_NAMES, NUM_JOINTS

HEADER: tuple[str, ...] = ("time",) + tuple(f"{n}_{a}" for n in JOINT_NAMES for a in "xyz")
NCOLS = len(HEADER)
WHAT = "time, 16 joints x 3"
_UP_RE = re.compile(r"#\s*up\s*:\s*(\S+)\s*$", re.I)


def write_native(path, time, joints, up: str = "z") -> Path:
    """Write a native recording: CSV for a ``.csv`` path, NPZ for ``.npz``.

    Args:
      path: the file to write (its suffix picks the format).
      time: [T] seconds.
      joints: [T, 16, 3] metres, JOINT_NAMES order, in a right-handed frame whose vertical axis is
        ``up`` ('z' by default; 'y', '-y', ... are recorded and rotated to +z on reading).
    Returns:
      the path written.
    """
    path = Path(path)
    time = np.asarray(time, dtype=np.float64).reshape(-1)
    joints = np.asarray(joints, dtype=np.float64)
    if joints.shape != (time.shape[0], NUM_JOINTS, 3):
        raise ValueError(
            f"joints must have shape ({time.shape[0]}, {NUM_JOINTS}, 3) to match time, "
            f"got {joints.shape}"
        )
    if time.shape[0] == 0:
        raise ValueError("cannot write an empty recording (no frames)")
    if not (np.all(np.isfinite(time)) and np.all(np.isfinite(joints))):
        raise ValueError("time and joints must be finite numbers")
    _parse_up(up)
    up = str(up).strip()
    suffix = path.suffix.lower()
    if suffix == ".npz":
        with open(path, "wb") as f:
            np.savez(f, time=time, joints=joints, up=np.array(up))
    elif suffix == ".csv":
        data = np.concatenate([time[:, None], joints.reshape(time.shape[0], -1)], axis=1)
        with open(path, "w", encoding="utf-8", newline="\n") as f:
            f.write("# mjx_imitation native recording: time in s, joints in m\n")
            f.write(f"# up: {up}\n")
            f.write(",".join(HEADER) + "\n")
            fmt = ["%.17g"] + ["%.10g"] * (NCOLS - 1)
            np.savetxt(f, data, fmt=fmt, delimiter=",")
    else:
        raise ValueError(f"native recordings are .csv or .npz files, got {path.name!r}")
    return path


def is_npz(path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(4) == b"PK\x03\x04"
    except OSError:
        return False


def read(path, *, up_axis=None) -> Recording:
    """Read a native CSV or NPZ recording (chosen by content: NPZ files are zip archives)."""
    path = Path(path)
    if is_npz(path):
        return _read_npz(path, up_axis)
    return _read_csv(path, up_axis)


def _read_csv(path: Path, up_axis) -> Recording:
    text = read_text(path)
    lines = text.splitlines()
    up_decl = None
    header_line = None
    data_rows: list[list[str]] = []
    data_lines: list[int] = []
    comments = []
    for i, raw in enumerate(lines):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("#"):
            comments.append(s)
            m = _UP_RE.match(s)
            if m:
                up_decl = m.group(1)
                try:
                    _parse_up(up_decl)
                except Exception:
                    raise InputFileError(
                        path,
                        f"expected '# up: <axis>' with x, y, z, -x, -y or -z, got {s!r}",
                        i + 1,
                    ) from None
            continue
        if header_line is None:
            cols = [c.strip() for c in s.split(",")]
            if tuple(cols) != HEADER:
                raise InputFileError(
                    path,
                    f"expected the header 'time,{HEADER[1]},{HEADER[2]},...,{HEADER[-1]}' "
                    f"({NCOLS} columns: time then the 16 joints x, y, z in JOINT_NAMES order), "
                    f"got {s[:60]!r}",
                    i + 1,
                )
            header_line = i + 1
            continue
        data_rows.append(s.split(","))
        data_lines.append(i + 1)
    if header_line is None:
        raise InputFileError(path, f"empty file: expected the header row 'time,{HEADER[1]},...'")
    if not data_rows:
        raise InputFileError(
            path, f"no frames: expected rows of {NCOLS} numbers ({WHAT}) after the header"
        )
    try:
        values = np.array(data_rows, dtype=np.float64)
        ok = values.ndim == 2 and values.shape[1] == NCOLS and np.all(np.isfinite(values))
    except ValueError:
        ok = False
    if not ok:
        for toks, ln in zip(data_rows, data_lines, strict=True):
            if len(toks) != NCOLS:
                raise InputFileError(
                    path, f"expected {NCOLS} numbers ({WHAT}), got {len(toks)}", ln
                )
            for k, t in enumerate(toks):
                v = number_or_none(t)
                if v is None or not np.isfinite(v):
                    raise InputFileError(
                        path,
                        f"expected a number in column {k + 1} ({HEADER[k]}), "
                        f"got {t.strip()[:40]!r}",
                        ln,
                    )
        values = np.array(data_rows, dtype=np.float64)
    up = default_up(up_axis, up_decl if up_decl is not None else "z")
    return finish(
        path,
        "native",
        time=values[:, 0],
        joints=values[:, 1:].reshape(-1, NUM_JOINTS, 3),
        source_frame=np.arange(values.shape[0]),
        confidence=None,
        up=up,
        lines=np.asarray(data_lines),
        metadata={
            "clock": "time column (s)",
            "units": "m",
            "comments": comments,
            "container": "csv",
        },
    )


def _read_npz(path: Path, up_axis) -> Recording:
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise InputFileError(
            path, f"expected a numpy .npz archive, could not read it: {e}"
        ) from None
    for key in ("time", "joints"):
        if key not in arrays:
            raise InputFileError(
                path, f"missing array {key!r}: expected arrays time[T] and joints[T,16,3]", key
            )
    time = arrays["time"]
    joints = arrays["joints"]
    if time.ndim != 1 or not np.issubdtype(time.dtype, np.number):
        raise InputFileError(
            path,
            f"expected a 1-D numeric array time[T], got shape {time.shape} {time.dtype}",
            "time",
        )
    t = time.shape[0]
    if joints.shape != (t, NUM_JOINTS, 3) or not np.issubdtype(joints.dtype, np.number):
        raise InputFileError(
            path,
            f"expected joints of shape ({t}, {NUM_JOINTS}, 3) numbers, "
            f"got {joints.shape} {joints.dtype}",
            "joints",
        )
    if t == 0:
        raise InputFileError(path, "no frames: time and joints are empty", "time")
    for key, a in (("time", time), ("joints", joints)):
        if not np.all(np.isfinite(a)):
            raise InputFileError(path, "expected finite numbers, got NaN or infinity", key)
    conf = None
    if "confidence" in arrays:
        conf = np.asarray(arrays["confidence"], dtype=np.float64)
        if conf.shape != (t, NUM_JOINTS) or not np.all((conf >= 0) & (conf <= 1)):
            raise InputFileError(
                path, f"expected confidence of shape ({t}, {NUM_JOINTS}) in 0..1", "confidence"
            )
    up_decl = "z"
    if "up" in arrays:
        up_decl = str(arrays["up"].reshape(()).item()) if arrays["up"].size == 1 else None
        try:
            _parse_up(up_decl)
        except Exception:
            raise InputFileError(
                path, f"expected up to be x, y, z, -x, -y or -z, got {arrays['up']!r}", "up"
            ) from None
    up = default_up(up_axis, up_decl)
    return finish(
        path,
        "native",
        time=time.astype(np.float64),
        joints=joints.astype(np.float64),
        source_frame=np.arange(t),
        confidence=conf,
        up=up,
        metadata={"clock": "time array (s)", "units": "m", "container": "npz"},
    )
