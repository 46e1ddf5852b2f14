"""Format detection by content (the file's first lines), with the suffix only as a tie-break.

Rules, in order: a zip archive (``PK\\x03\\x04``) is a native NPZ; a first line ``HIERARCHY`` is
BVH; a header ``time,HIP_CENTER_x,...`` after optional ``#`` comments is native CSV; a first
line holding one integer followed by a line holding one integer is NTU ``.skeleton``; otherwise
the number of whitespace-separated numbers on the first data line decides: 61 UTKinect, 81
MSRC-12, 4 MSR Action3D.
"""

from __future__ import annotations

from pathlib import Path

from mjx_imitation.errors import InputFileError

FORMATS: tuple[str, ...] = ("utkinect", "msr3d", "msrc12", "ntu", "bvh", "native")
_BY_COUNT = {61: "utkinect", 81: "msrc12", 4: "msr3d"}
_SUFFIX = {".bvh": "bvh", ".skeleton": "ntu", ".npz": "native"}


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def detect_format(path) -> str:
    """The format name of ``path`` from its content; InputFileError if it cannot tell."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(1 << 16)
    except OSError as e:
        raise InputFileError(path, f"cannot read the file: {e.strerror or e}") from None
    if head.startswith(b"PK\x03\x04"):
        return "native"
    if head.startswith(b"\xef\xbb\xbf"):
        head = head[3:]
    text = head.decode("utf-8", errors="replace")
    lines = text.splitlines()
    if len(head) == (1 << 16) and lines:
        lines = lines[:-1]  # the last one may be cut by the read limit
    content = [(i + 1, ln.strip()) for i, ln in enumerate(lines) if ln.strip()]
    if not content:
        raise InputFileError(path, "empty file: no content to detect the format from")
    first_no, first = content[0]
    if first.upper().startswith("HIERARCHY"):
        return "bvh"
    data = [(n, s) for n, s in content if not s.startswith("#")]
    if data and data[0][1].replace(" ", "").lower().startswith("time,hip_center_x"):
        return "native"
    if data:
        first_no, first = data[0]
        toks = first.split()
        if (
            len(toks) == 1
            and toks[0].isdigit()
            and len(data) > 1
            and len(data[1][1].split()) == 1
            and data[1][1].split()[0].isdigit()
        ):
            return "ntu"
        if toks and all(_is_number(t) for t in toks) and len(toks) in _BY_COUNT:
            return _BY_COUNT[len(toks)]
    guess = _SUFFIX.get(path.suffix.lower())
    if guess is not None:
        return guess
    raise InputFileError(
        path,
        f"cannot tell the mocap format from the content (first line: {first[:60]!r}); "
        f"pass format= one of: {', '.join(FORMATS)}",
        first_no,
    )
