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

import os
import re
import zipfile
import zlib
from pathlib import Path

import numpy as np

from mjx_imitation.errors import InputFileError
from mjx_imitation.mocap.limits import RecordingLimits, check_frames
from mjx_imitation.mocap.recording import Recording, _parse_up, default_up, finish, number_or_none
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


def read(path, *, up_axis=None, limits: RecordingLimits | None = None) -> Recording:
    """Read a native CSV or NPZ recording (chosen by content: NPZ files are zip archives).

    ``limits`` (:class:`~mjx_imitation.mocap.limits.RecordingLimits`, default its defaults):
    a CSV is refused at its first row past ``max_frames``; an NPZ whose headers declare more
    than ``max_frames`` rows, more than ``npz_max_bytes``, or more than ``npz_max_ratio`` times
    the file's size is refused before any array is loaded (RecordingLimitError).
    """
    path = Path(path)
    limits = limits or RecordingLimits()
    if is_npz(path):
        return _read_npz(path, up_axis, limits)
    return _read_csv(path, up_axis, limits)


# Data rows parsed at once (numpy's C parser), so that a long file is never held as Python
# strings: a few MB of text at a time.
_BATCH_ROWS = 1 << 15


def _text_of(path: Path, raw: bytes, lineno: int) -> str:
    """One line of the file as text; InputFileError naming the line at a non-UTF-8 byte."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputFileError(
            path, f"expected a text file, got the non-text byte 0x{raw[e.start]:02x}", lineno
        ) from None


def _file_lines(path: Path, f):
    """(line number, stripped line) of a text file read as bytes, numbered as
    ``str.splitlines`` numbers them; a line is bytes where its block of the file is plain ASCII
    with only LF or CR LF line ends (the fast path), else str."""
    lineno = 0
    rest = b""
    first = True
    while True:
        block = f.read(_BLOCK_BYTES)
        if first:
            first = False
            if block.startswith(b"\xef\xbb\xbf"):
                block = block[3:]
        if not block:
            break
        block = rest + block
        cut = block.rfind(b"\n") + 1
        block, rest = block[:cut], block[cut:]
        if not block:
            continue
        lines = block.split(b"\n")[:-1]
        if block.isascii() and not _other_line_ends(block):
            for raw in lines:
                lineno += 1
                yield lineno, raw.strip()
            continue
        for raw in lines:
            for part in _split_line(path, raw, lineno + 1):
                lineno += 1
                yield lineno, part
    if rest:
        for part in _split_line(path, rest, lineno + 1):
            lineno += 1
            yield lineno, part


_BLOCK_BYTES = 1 << 22  # read at once


def _other_line_ends(block: bytes) -> bool:
    """Whether ``block`` holds a line end str.splitlines knows besides LF and CR LF: a lone CR,
    VT, FF, FS, GS or RS (the Unicode ones are not ASCII: such a block takes the slow path)."""
    return (any(c in block for c in (b"\x0b", b"\x0c", b"\x1c", b"\x1d", b"\x1e"))
            or block.count(b"\r") != block.count(b"\r\n"))


def _split_line(path: Path, raw: bytes, lineno: int) -> list[str]:
    """The stripped lines ``str.splitlines`` makes of one LF-ended line of the file."""
    return [part.strip() for part in _text_of(path, raw, lineno).splitlines() or [""]]


def _batch_values(path: Path, rows: list, linenos: list) -> np.ndarray:
    """[n, NCOLS] float64 of n data rows (bytes or str); InputFileError at the first bad one."""
    try:
        values = np.loadtxt(rows, delimiter=",", dtype=np.float64, ndmin=2, comments=None,
                            encoding="latin-1")
        if values.shape == (len(rows), NCOLS) and np.all(np.isfinite(values)):
            return values
    except ValueError:
        pass
    # numpy refused something (or it is not finite): find the first bad row, or parse as Python
    # does (float() takes a few spellings numpy's parser does not)
    toks_all = []
    for raw, ln in zip(rows, linenos, strict=True):
        line = raw if isinstance(raw, str) else _text_of(path, raw, ln)
        toks = line.split(",")
        if len(toks) != NCOLS:
            raise InputFileError(path, f"expected {NCOLS} numbers ({WHAT}), got {len(toks)}", ln)
        for k, t in enumerate(toks):
            v = number_or_none(t)
            if v is None or not np.isfinite(v):
                raise InputFileError(
                    path, f"expected a number in column {k + 1} ({HEADER[k]}), got {t.strip()[:40]!r}",
                    ln)
        toks_all.append(toks)
    return np.array(toks_all, dtype=np.float64)


def _read_csv(path: Path, up_axis, limits: RecordingLimits) -> Recording:
    try:
        f = open(path, "rb")
        size = os.fstat(f.fileno()).st_size
    except OSError as e:
        raise InputFileError(path, f"cannot read the file: {e.strerror or e}") from None
    # At most this many rows fit in the file (a row is at least 2 * NCOLS - 1 bytes), and at
    # most max_frames are read: the arrays are allocated once at that size (untouched pages
    # take no memory) and filled batch by batch.
    cap = min(size // (2 * NCOLS - 1) + 1, limits.max_frames + 1)
    up_decl = None
    header_line = None
    comments = []
    time = joints = None
    line_of_row = None
    n = 0
    batch: list = []
    batch_lines: list[int] = []

    def flush():
        nonlocal n
        values = _batch_values(path, batch, batch_lines)
        k = len(values)
        time[n:n + k] = values[:, 0]
        joints[n:n + k] = values[:, 1:]
        line_of_row[n:n + k] = batch_lines
        n += k
        batch.clear()
        batch_lines.clear()

    with f:
        try:
            for lineno, s in _file_lines(path, f):
                if not s:
                    continue
                if s[:1] in ("#", b"#"):
                    s = s if isinstance(s, str) else s.decode("ascii")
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
                                lineno,
                            ) from None
                    continue
                if header_line is None:
                    s = s if isinstance(s, str) else s.decode("ascii")
                    cols = [c.strip() for c in s.split(",")]
                    if tuple(cols) != HEADER:
                        raise InputFileError(
                            path,
                            f"expected the header 'time,{HEADER[1]},{HEADER[2]},...,{HEADER[-1]}' "
                            f"({NCOLS} columns: time then the 16 joints x, y, z in JOINT_NAMES order), "
                            f"got {s[:60]!r}",
                            lineno,
                        )
                    header_line = lineno
                    time = np.empty(cap)
                    joints = np.empty((cap, NCOLS - 1))
                    line_of_row = np.empty(cap, np.int64)
                    continue
                if n + len(batch) >= limits.max_frames:
                    check_frames(path, limits.max_frames + 1, limits, at_least=True)
                batch.append(s)
                batch_lines.append(lineno)
                if len(batch) >= _BATCH_ROWS:
                    flush()
            if batch:
                flush()
        except OSError as e:
            raise InputFileError(path, f"cannot read the file: {e.strerror or e}") from None
    if header_line is None:
        raise InputFileError(path, f"empty file: expected the header row 'time,{HEADER[1]},...'")
    if not n:
        raise InputFileError(
            path, f"no frames: expected rows of {NCOLS} numbers ({WHAT}) after the header"
        )
    up = default_up(up_axis, up_decl if up_decl is not None else "z")
    return finish(
        path,
        "native",
        time=time[:n],
        joints=joints[:n].reshape(n, NUM_JOINTS, 3),
        source_frame=np.arange(n),
        confidence=None,
        up=up,
        lines=line_of_row[:n],
        metadata={
            "clock": "time column (s)",
            "units": "m",
            "comments": comments,
            "container": "csv",
        },
    )


# The arrays of an NPZ that are read (any other is left in the archive).
_NPZ_ARRAYS = ("time", "joints", "confidence", "up")


def _npz_headers(path: Path) -> tuple[dict, int]:
    """{name: (shape, dtype)} of the arrays of an NPZ that are read, from their .npy headers
    (nothing is decompressed beyond the headers), and the file's size in bytes."""
    try:
        size = path.stat().st_size
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            out = {}
            for key in _NPZ_ARRAYS:
                member = key + ".npy"
                if member not in names:
                    continue
                with zf.open(member) as fp:
                    version = np.lib.format.read_magic(fp)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(fp)
                    elif version == (2, 0):
                        shape, _, dtype = np.lib.format.read_array_header_2_0(fp)
                    else:
                        shape, _, dtype = np.lib.format._read_array_header(fp, version)
                out[key] = (tuple(int(d) for d in shape), dtype)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as e:
        raise InputFileError(
            path, f"expected a numpy .npz archive, could not read it: {e}"
        ) from None
    return out, size


def _read_npz(path: Path, up_axis, limits: RecordingLimits) -> Recording:
    headers, size = _npz_headers(path)
    for key in ("time", "joints"):
        if key not in headers:
            raise InputFileError(
                path, f"missing array {key!r}: expected arrays time[T] and joints[T,16,3]", key
            )
    # shapes and kinds from the headers, so that nothing out of bounds is ever allocated
    shape, dtype = headers["time"]
    if len(shape) != 1 or not np.issubdtype(dtype, np.number):
        raise InputFileError(
            path, f"expected a 1-D numeric array time[T], got shape {shape} {dtype}", "time")
    t = shape[0]
    shape, dtype = headers["joints"]
    if shape != (t, NUM_JOINTS, 3) or not np.issubdtype(dtype, np.number):
        raise InputFileError(
            path, f"expected joints of shape ({t}, {NUM_JOINTS}, 3) numbers, got {shape} {dtype}",
            "joints")
    if "confidence" in headers and (headers["confidence"][0] != (t, NUM_JOINTS)
                                    or not np.issubdtype(headers["confidence"][1], np.number)):
        raise InputFileError(
            path, f"expected confidence of shape ({t}, {NUM_JOINTS}) in 0..1", "confidence")
    if "up" in headers and int(np.prod(headers["up"][0])) * headers["up"][1].itemsize > 4096:
        raise InputFileError(path, f"expected up to be x, y, z, -x, -y or -z, got an array of "
                             f"shape {headers['up'][0]} {headers['up'][1]}", "up")
    declared = sum(int(np.prod(sh)) * dt.itemsize for sh, dt in headers.values())
    limits.check_npz(path, t, declared, size)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in headers}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as e:
        raise InputFileError(
            path, f"expected a numpy .npz archive, could not read it: {e}"
        ) from None
    time = arrays["time"]
    joints = arrays["joints"]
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
        time=np.asarray(time, dtype=np.float64),
        joints=np.asarray(joints, dtype=np.float64),
        source_frame=np.arange(t),
        confidence=conf,
        up=up,
        metadata={"clock": "time array (s)", "units": "m", "container": "npz"},
    )
