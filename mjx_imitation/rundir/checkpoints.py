"""Orbax checkpoints of a run's whole learning state, each with the SHA-256 of its files and of its
state beside it; a corrupt one is skipped for the newest intact one (and set aside), with a one-line
warning.

A checkpoint's files are checked against ``files.sha256`` before orbax reads any of them: orbax
reads a checkpoint's arrays concurrently in an asyncio loop that it closes at the first failed
read, and the reads still in flight then call into the closed loop, each printing a
``RuntimeError: Event loop is closed`` traceback; a checkpoint whose bytes are what orbax wrote
gives none. ``state.sha256`` then checks the state restored. A checkpoint written before
files.sha256 was is checked for orbax's own files first (its metadata, its OCDBT manifest, at
least one data file), then by orbax and state.sha256: a data file lost among several can still
reach orbax's noisy failure there.
"""

from __future__ import annotations

import hashlib
import os
import re
import warnings
from pathlib import Path

import numpy as np

from mjx_imitation.errors import InputWarning
from mjx_imitation.rundir.files import (DIGEST_FILE, FILES_DIGEST_FILE, CorruptCheckpointError, RunDirError,
                                        write_text_atomic)

_OWN_FILES = frozenset({DIGEST_FILE, FILES_DIGEST_FILE})


def file_digests(step_dir: Path) -> dict[str, str]:
    """SHA-256 (hex) of every file under a checkpoint's directory but the digest files, by path
    relative to it (POSIX form)."""
    out = {}
    for path in sorted(step_dir.rglob("*")):
        rel = path.relative_to(step_dir).as_posix()
        if path.is_file() and rel not in _OWN_FILES:
            h = hashlib.sha256()
            with open(path, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    h.update(block)
            out[rel] = h.hexdigest()
    return out


def _files_listing(digests: dict[str, str]) -> str:
    """files.sha256's text: ``<sha256>  <path>`` lines, as sha256sum writes them."""
    return "".join(f"{digest}  {rel}\n" for rel, digest in digests.items())


def _read_files_listing(text: str) -> dict[str, str]:
    out = {}
    for n, line in enumerate(text.splitlines(), 1):
        digest, sep, rel = line.partition("  ")
        if not sep or not re.fullmatch(r"[0-9a-f]{64}", digest) or not rel:
            raise ValueError(f"line {n} is not '<sha256>  <path>'")
        out[rel] = digest
    if not out:
        raise ValueError("it lists no file")
    return out


def _first_line(err, limit: int = 160) -> str:
    """An exception's message cut to one short line (tensorstore appends its whole spec)."""
    text = (str(err).strip().splitlines() or [type(err).__name__])[0]
    text = re.split(r" \[tensorstore_spec", text)[0]
    text = re.sub(r'Error opening "\w+" driver: ', "", text)
    text = re.sub(r' in OCDBT database at local file "[^"]*"', "", text)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def state_digest(tree) -> str:
    """SHA-256 (hex) of a state tree: every leaf's key path, dtype, shape and bytes, keys sorted."""
    h = hashlib.sha256()

    def walk(node, key):
        if isinstance(node, dict):
            for k in sorted(node):
                walk(node[k], f"{key}/{k}")
            return
        a = np.ascontiguousarray(np.asarray(node))
        h.update(f"{key}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())

    walk(tree, "")
    return h.hexdigest()


class Checkpointer:
    """orbax CheckpointManager over the learning state (:func:`empty_state`), two kept.

    Each saved step also gets ``state.sha256`` (:func:`state_digest`), so a restore detects bytes
    that changed without orbax noticing; steps without it (older runs) are checked by orbax alone.
    """

    # What orbax/tensorstore raise for a checkpoint with missing, zeroed or flipped files
    # (NOT_FOUND, DATA_LOSS, OUT_OF_RANGE, FAILED_PRECONDITION are ValueErrors; bad JSON too).
    CORRUPT = (ValueError, OSError, KeyError, TypeError, EOFError)

    def __init__(self, directory: Path):
        import orbax.checkpoint as ocp

        from mjx_imitation import devices

        self._ocp = ocp
        self.directory = Path(directory).resolve()
        self._options = ocp.CheckpointManagerOptions(**{
            "max_to_keep": 2, "create": True, "enable_async_checkpointing": False,
            **devices.checkpoint_options(directory)})
        self.manager = ocp.CheckpointManager(self.directory, options=self._options)

    def latest(self):
        return self.manager.latest_step()

    def all_steps(self) -> list[int]:
        return sorted(self.manager.all_steps())

    def save(self, step: int, tree) -> None:
        """Write checkpoint ``step``, its files.sha256 and its state.sha256. Listed in
        :data:`UNINTERRUPTIBLE`: an orbax save cut half-way leaves a half-made step."""
        self.manager.save(step, args=self._ocp.args.StandardSave(tree))
        self.manager.wait_until_finished()
        step_dir = self.directory / str(step)
        if step_dir.is_dir():  # orbax's finished step (absent only for another step-name format)
            write_text_atomic(step_dir / FILES_DIGEST_FILE, _files_listing(file_digests(step_dir)))
            write_text_atomic(step_dir / DIGEST_FILE, state_digest(as_numpy(tree)) + "\n")

    def restore(self, step: int, like):
        return self.manager.restore(step, args=self._ocp.args.StandardRestore(like))

    def restore_intact(self, step: int, like) -> dict:
        """The state of checkpoint ``step`` as numpy arrays, checked: CorruptCheckpointError when a
        file differs from files.sha256 or is missing, orbax cannot read it, its digest differs from
        state.sha256 or its ``step`` entry is wrong."""
        where = self.directory / str(step)
        _check_files(where, step)
        try:
            tree = as_numpy(self.restore(step, like))
        except self.CORRUPT as err:
            # A failed restore can leave the manager's item handlers set up for the broken step
            # (a missing item makes it expect several): a fresh manager reads the next one.
            self.manager.close()
            self.manager = self._ocp.CheckpointManager(self.directory, options=self._options)
            raise CorruptCheckpointError(where, step, f"cannot be restored ({type(err).__name__}: "
                                                      f"{_first_line(err)})") from None
        digest = where / DIGEST_FILE
        if digest.is_file():
            try:
                want = digest.read_text().strip()
            except (OSError, UnicodeDecodeError) as err:
                raise CorruptCheckpointError(where, step, f"{DIGEST_FILE} cannot be read ({err})") from None
            if state_digest(tree) != want:
                raise CorruptCheckpointError(where, step, f"its state differs from its {DIGEST_FILE} "
                                                          "(changed bytes)")
        if "step" in tree and int(np.asarray(tree["step"])) != int(step):
            raise CorruptCheckpointError(where, step, f"holds step {int(np.asarray(tree['step']))}, "
                                                      f"not {step}")
        return tree

    def set_aside(self, step: int) -> Path:
        """Move checkpoint ``step`` (a corrupt one) out of orbax's way, to DIR/corrupt_checkpoints/,
        so a resumed run can write that step again; nothing is deleted. Returns where it went."""
        src = self.directory / str(step)
        dest_dir = self.directory.parent / "corrupt_checkpoints"
        dest_dir.mkdir(exist_ok=True)
        dest, n = dest_dir / str(step), 1
        while dest.exists():
            n += 1
            dest = dest_dir / f"{step}.{n}"
        os.replace(src, dest)
        self.manager.reload()
        return dest

    def restore_latest_intact(self, like, warn: bool = True) -> tuple[int | None, dict | None, list]:
        """The newest checkpoint that restores intact: (step, state, skipped), skipped = the newer
        CorruptCheckpointErrors (each also an InputWarning unless ``warn`` is False); (None, None,
        []) without any checkpoint. RunDirError when every checkpoint is corrupt."""
        skipped = []
        for step in reversed(self.all_steps()):
            try:
                tree = self.restore_intact(step, like)
            except CorruptCheckpointError as err:
                skipped.append(err)
                continue
            if warn:
                for err in skipped:
                    warnings.warn(InputWarning(f"{err.path}: corrupt checkpoint skipped for checkpoint "
                                               f"{step}: {err.reason}"), stacklevel=2)
            return step, tree, skipped
        if skipped:
            raise RunDirError(self.directory, "no intact checkpoint: " + "; ".join(
                f"{e.step}: {e.reason}" for e in skipped))
        return None, None, []

    def close(self):
        self.manager.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# What a signal handler must not cut (mjx_imitation.cli._signals waits until they return).
UNINTERRUPTIBLE = (Checkpointer.save,)


def _check_files(where: Path, step: int) -> None:
    """CorruptCheckpointError when a file that files.sha256 lists is missing or differs from it
    (nothing to check where there is no files.sha256)."""
    listing = where / FILES_DIGEST_FILE
    if not listing.is_file():
        _check_orbax_layout(where, step)
        return
    try:
        want = _read_files_listing(listing.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise CorruptCheckpointError(where, step, f"{FILES_DIGEST_FILE} cannot be read ({err})") from None
    have = file_digests(where)
    missing = [rel for rel in want if rel not in have]
    changed = [rel for rel in want if rel in have and have[rel] != want[rel]]
    for kind, rels in (("missing", missing), ("changed (its SHA-256 differs from files.sha256)", changed)):
        if rels:
            more = f" and {len(rels) - 1} more" if len(rels) > 1 else ""
            raise CorruptCheckpointError(where, step, f"{rels[0]}{more} {kind}")


# The files of an orbax (OCDBT) checkpoint that every restore reads, relative to the step's directory.
_ORBAX_FILES = ("default/_METADATA", "default/manifest.ocdbt")


def _check_orbax_layout(where: Path, step: int) -> None:
    """CorruptCheckpointError when a checkpoint without files.sha256 lacks a file that every
    orbax restore reads (:data:`_ORBAX_FILES`) or has no data file (``default/**/d/*``)."""
    for rel in _ORBAX_FILES:
        if not (where / rel).is_file():
            raise CorruptCheckpointError(where, step, f"{rel} missing")
    if not any(p.is_file() and p.parent.name == "d" for p in (where / "default").rglob("*")):
        raise CorruptCheckpointError(where, step, "no data file in default/ (default/**/d/* missing)")


def as_numpy(tree):
    """A restored state tree with every leaf a numpy array (nested dicts as they are)."""
    if isinstance(tree, dict):
        return {k: as_numpy(v) for k, v in tree.items()}
    return np.asarray(tree)
