"""MP4 files: frames [H, W, 3] uint8 written as H.264 (yuv420p, plays everywhere) and read back,
through imageio-ffmpeg (the video file layer of :mod:`mjx_imitation.viz.render`)."""

from __future__ import annotations

import contextlib
import os
import warnings
from pathlib import Path
from typing import Iterator

import numpy as np

from mjx_imitation.errors import RenderUnavailableError


@contextlib.contextmanager
def _exec_not_fork():
    """Silence JAX's os.fork() warning while ffmpeg is started: subprocess forks and at once
    execs ffmpeg, so none of JAX's threads is used in the child (the deadlock it warns of)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
        yield


class Mp4Writer:
    """Frames [H, W, 3] uint8 into an H.264 MP4 (yuv420p, plays everywhere) via imageio-ffmpeg.

    Written to ``FILE.partial.mp4`` and renamed on :meth:`close`, so an interrupted render
    leaves no half file under the final name. Use as a context manager.
    """

    def __init__(self, path, width: int, height: int, fps: float):
        try:
            import imageio_ffmpeg
        except ImportError:
            raise RenderUnavailableError(
                "MP4 writing needs imageio-ffmpeg: pip install 'mjx-imitation[render]' "
                "(or pip install imageio-ffmpeg)"
            ) from None
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = self.path.with_name(self.path.stem + ".partial.mp4")
        self._size = (width, height)
        self._gen = imageio_ffmpeg.write_frames(
            str(self._partial), self._size, fps=fps, codec="libx264", pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p", macro_block_size=2, quality=7, ffmpeg_log_level="error",
        )
        with _exec_not_fork():
            self._gen.send(None)  # starts ffmpeg
        self.frames = 0

    def write(self, frame: np.ndarray) -> None:
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if frame.shape != (self._size[1], self._size[0], 3):
            raise ValueError(f"frame of shape {frame.shape}, expected {(self._size[1], self._size[0], 3)}")
        self._gen.send(frame)
        self.frames += 1

    def close(self, keep: bool = True) -> None:
        if self._gen is None:
            return
        self._gen.close()
        self._gen = None
        if keep:
            os.replace(self._partial, self.path)
        else:
            self._partial.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(keep=exc_type is None)


def iter_mp4_frames(path) -> Iterator[np.ndarray]:
    """Decode an MP4 back into RGB frames [H, W, 3] uint8 (imageio-ffmpeg), e.g. for checks."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    with _exec_not_fork():
        meta = next(reader)  # starts ffmpeg
    w, h = meta["size"]
    for buf in reader:
        yield np.frombuffer(buf, np.uint8).reshape(h, w, 3)
