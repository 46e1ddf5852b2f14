"""A run directory's file names, its errors, and the atomic writers every output goes through;
the lock a launch holds on its directory."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path


from mjx_imitation.errors import InputFileError


SCHEMA_VERSION = 2
CONFIG_FILE = "config.yaml"
METRICS_FILE = "metrics.json"
EVALUATION_FILE = "evaluation.json"
DEMONSTRATION_FILE = "demonstration.npz"
CHECKPOINT_DIR = "checkpoints"
DIGEST_FILE = "state.sha256"  # in checkpoints/<step>/, beside orbax's files
FILES_DIGEST_FILE = "files.sha256"  # in checkpoints/<step>/: the SHA-256 of each of orbax's files
LOCK_FILE = ".lock"


class RunDirError(InputFileError):
    """A run directory (or one of its files) is missing, malformed or inconsistent."""


class CorruptCheckpointError(RunDirError):
    """One checkpoint cannot be restored intact. Attributes: step, and (InputFileError's) reason."""

    def __init__(self, path, step: int, reason: str):
        super().__init__(path, reason)
        self.step = int(step)


class RunDirLockedError(RunDirError):
    """The run directory is in use: another launch holds DIR/.lock (the message names its pid)."""


def finite_or_null(x):
    """JSON has no NaN: non-finite floats become null (recursively through dicts and lists)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: finite_or_null(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite_or_null(v) for v in x]
    return x


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` (UTF-8) so a reader never sees half a file: :func:`write_bytes_atomic`."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path, data: bytes) -> None:
    """Write ``data`` so a reader never sees half a file: the temporary ``<name>.tmp`` beside it,
    flushed to disk (fsync), then renamed over ``path``.

    The temporary is removed if writing fails (an OSError, re-raised, or an interrupt); nothing
    is made but the file, and an old file of that name stays whole. The one atomic writer:
    metrics.json, state.sha256, the report, export's files, the segmentation plot and the command
    line's outputs (``cli._common.write_text_atomic``) all go through it.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json_atomic(path, obj) -> None:
    """Write JSON atomically (:func:`write_text_atomic`); non-finite floats become null."""
    write_text_atomic(path, json.dumps(finite_or_null(obj), allow_nan=False) + "\n")


class RunLock:
    """``fcntl.flock`` on DIR/.lock, held from :meth:`acquire` to :meth:`release` (or as a context
    manager). The file holds the holder's pid; the lock ends with the process however it ends."""

    def __init__(self, path):
        self.path = Path(path)
        self._fd = None

    def acquire(self) -> "RunLock":
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise RunDirLockedError(self.path.parent, f"in use by another launch (pid {holder}, holding "
                                    f"{LOCK_FILE}); wait for it to end or choose another --out") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            import fcntl

            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
