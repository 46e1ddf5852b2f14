"""Segmentation of a long recording in bounded memory: the jitted core run on overlapping chunks.

The core (:func:`mjx_imitation.segmentation.core.segment_arrays`) holds every sliding window of
a recording at once: about 30 kB per analysis frame, 8.7 GB for a recording of 300,000 frames. A
frame's outputs depend on a bounded neighbourhood of it only (:func:`context_frames`: 79 frames,
2.6 s, either side at the defaults), so the analysis grid is cut into chunks of ``chunk_frames``
frames overlapping by twice that; each chunk is resampled, turned into link postures and run
through the core on its own, and keeps only the frames whose whole neighbourhood lies inside it
(:func:`_plan`). Chunks start on the core's window grid, so every window a kept frame sees is a
window of the whole recording, scored on the same frames; the last chunk ends as the whole
recording padded to its length bucket does.

So the labels, segments and tau_m are those of the recording segmented in one piece; the
similarities, scores, periods and phases equal them to float32 rounding: XLA compiles the core for
each shape, and a sum over the windows of a chunk may round its last bit differently than over
the windows of the whole recording (a label then differs only where two scores, or a score and
a threshold, are within that rounding). ``tests/test_segment_long.py`` checks it on real
recordings, alone and tiled.

The rules that read whole runs of a label or longer stretches of joints
(:mod:`mjx_imitation.segmentation.unknown_rules`) get per-frame measures from each chunk
(:func:`mjx_imitation.segmentation.unknown_rules.frame_measures`) and run once over the joined recording,
as in one piece; so does the two-hand wave rule (:mod:`mjx_imitation.segmentation.two_hand_wave`).
Memory: the recording itself, one chunk of the core (about 400 MB at CHUNK_FRAMES, the compiled
program's buffers), and about 150 bytes per analysis frame for the joined per-frame arrays
(label, scores, measures).
"""

from __future__ import annotations

import jax
import numpy as np

from mjx_imitation import similarity as sim
from mjx_imitation.segmentation.config import UNKNOWN_INDEX, SegmentationConfig
from mjx_imitation.segmentation.core import _banks, _segment_arrays
from mjx_imitation.segmentation.two_hand_wave import two_hand_wave
from mjx_imitation.segmentation.unknown_rules import (FrameMeasures, frame_measures, join_measures,
                                                      measures_unknown)

__all__ = ["CHUNK_FRAMES", "IN_MEMORY_MAX_FRAMES", "chunk_count", "context_frames", "grid_length",
           "segment_windowed"]

CHUNK_FRAMES = 8192
"""Analysis frames per run of the core (overlap included): 4.6 min at 30 Hz."""
IN_MEMORY_MAX_FRAMES = 1 << 15
"""Recordings of at most this many analysis frames (18.2 min at 30 Hz; 1.4 GB peak RSS) are
segmented in one piece, longer ones in chunks."""

# The outputs the chunks give back (SegmentArrays' fields but the per-link S terms, which no rule
# after the core reads).
_FIELDS = ("label", "similarity", "score", "s", "period", "phase", "tau", "valid")


def grid_length(recording, rate_hz: float) -> int:
    """Frames of ``recording`` resampled at ``rate_hz`` (:meth:`Recording.resample`'s grid)."""
    t = recording.time
    return int(np.floor((t[-1] - t[0]) * float(rate_hz) + 1e-9)) + 1


def _window_sizes(config: SegmentationConfig):
    w = config.window_frames
    wp = max(config.period_window_frames, w)
    # the period window of the window starting at s starts at s + d (same centre, clipped to the
    # recording's ends)
    d = (w - 1) // 2 - (wp - 1) // 2
    half, _ = sim.gaussian_kernel(config.smooth_s, config.rate_hz)
    return w, wp, d, half


def context_frames(config: SegmentationConfig) -> int:
    """Analysis frames on either side of a frame that its outputs from the core depend on.

    A frame's label, S, scores and tau_m come from the windows holding it (starts s in
    [t - w + 1, t], w = window_frames), each scored on its own frames and on its period window
    (wp frames, the same centre, so from s + d to s + d + wp, d <= 0), all of them on postures
    smoothed by a Gaussian of half-width ``half`` frames; the still and held-posture rules read
    centred boxes of still_s and unknown_window_s of those postures. So frame t depends on raw
    frames t - (w - 1 - d + half) ... t + (max(w, d + wp) - 1 + half) and on the boxes' reach,
    79 frames (2.6 s) either side at the defaults.
    """
    w, wp, d, half = _window_sizes(config)
    before = w - 1 - d + half
    after = max(w, d + wp) - 1 + half
    reach = 0
    for seconds in (config.still_s, config.unknown_window_s):
        width = max(1, int(round(seconds * config.rate_hz)))
        reach = max(reach, width // 2 + half, width - width // 2 - 1 + half)
    return max(before, after, reach)


def _whole_shape(t_len: int, config: SegmentationConfig):
    """(total, windows) of the core's run on the whole recording padded to its length bucket."""
    from mjx_imitation.segmentation import bucket_length

    w, wp, _, _ = _window_sizes(config)
    total = max(bucket_length(t_len), wp)
    return total, max(1, -(-(total - w) // config.hop_frames) + 1)


def _plan(t_len: int, config: SegmentationConfig, chunk_frames: int):
    """The chunks: (start, frames, keep_from, keep_to) on the analysis grid, the kept stretches
    tiling [0, t_len); and the nearest-window rule of the whole recording.

    Every chunk starts on a multiple of two hops: on the core's window grid, and with the same
    parity of window index, so that the arithmetic nearest window (which rounds half to even)
    is the same window. A chunk keeps the frames at least ``context_frames`` from its cut ends.
    The last one ends as the whole recording does: padded to the whole recording's length
    bucket where that bucket ends within reach of the last frames (its last window and period
    windows are then clamped to the bucket's end, and so are the chunk's); otherwise padded far
    enough that no window of the last frames is clamped, in either.
    """
    w, wp, d, _ = _window_sizes(config)
    step = 2 * config.hop_frames
    ctx = context_frames(config)
    if chunk_frames < 2 * ctx + 2 * step + wp:
        raise ValueError(f"chunk_frames must be >= {2 * ctx + 2 * step + wp}, got {chunk_frames}")
    total, n_win = _whole_shape(t_len, config)
    end_reach = max(w, wp + d - 1)  # padding past the last frame that no window of it reaches
    if total - t_len >= end_reach:
        last = max(0, -(-(t_len + end_reach - chunk_frames) // step) * step)
        last_frames = chunk_frames
    else:  # as the bucket ends (a second compiled shape, unless it happens to be chunk_frames)
        last = max(0, (total - chunk_frames) // step * step)
        last_frames = total - last
    chunks = []
    keep = 0
    if last > 0:
        start = 0
        while True:
            end = start + chunk_frames - ctx
            if end >= last + ctx:
                chunks.append((start, chunk_frames, keep, last + ctx))
                keep = last + ctx
                break
            chunks.append((start, chunk_frames, keep, end))
            keep = end
            start = (end - ctx) // step * step
    chunks.append((last, last_frames, keep, t_len))
    return chunks, bool(n_win * total <= 4_000_000)


_banks_jit = jax.jit(_banks, static_argnames=("config", "num_frames"))


def bank_postures(repertoire, config: SegmentationConfig):
    """The robot postures every window of ``config`` is scored against
    (:func:`~mjx_imitation.segmentation.core._banks`), jitted (JAX keeps one program per config)."""
    return _banks_jit(repertoire, config, config.window_frames)


def segment_windowed(recording, repertoire, config: SegmentationConfig,
                     chunk_frames: int = CHUNK_FRAMES):
    """The core's per-frame outputs and the whole-recording unknown rules, chunk by chunk.

    Returns (out, grid_time): ``out`` the dict :func:`mjx_imitation.segmentation.segments.build_result` takes
    (label with the unknown and two-hand wave rules applied, similarity, score [T, M], s [T, M],
    period, phase, tau, valid, each [T] on the analysis grid) and grid_time [T] (s, the file's clock), equal to
    what :func:`mjx_imitation.segmentation.segment_recording` computes in one piece.
    """
    from mjx_imitation.segmentation import human_link_postures, pad_to

    t_len = grid_length(recording, config.rate_hz)
    chunks, nearest_valid = _plan(t_len, config, chunk_frames)
    num_mod = len(repertoire.names)
    out = {
        "label": np.empty(t_len, np.int32), "similarity": np.empty(t_len, np.float32),
        "score": np.empty((t_len, num_mod), np.float32), "s": np.empty((t_len, num_mod), np.float32),
        "period": np.empty(t_len, np.float32), "phase": np.empty(t_len, np.float32),
        "tau": np.empty(t_len, np.float32), "valid": np.empty(t_len, bool),
    }  # fmt: skip
    mask_all = np.empty(t_len, bool)
    measures: list[FrameMeasures] = []
    banks = bank_postures(repertoire, config)  # the same robot postures for every chunk: made once
    for start, frames, keep_from, keep_to in chunks:
        stop = min(start + frames, t_len)
        phi, mask, res = human_link_postures(recording, config, start=start, stop=stop, rows=frames)
        joints = res.joints
        phi_p, mask_p = pad_to(phi, mask, frames)
        res = _segment_arrays(phi_p, mask_p, repertoire, config, nearest_valid=nearest_valid,
                              banks=banks)
        keep = slice(keep_from - start, keep_to - start)
        for k in _FIELDS:
            out[k][keep_from:keep_to] = np.asarray(jax.device_get(getattr(res, k)))[keep]
        del res
        mask_all[keep_from:keep_to] = mask[keep]
        measures.append(frame_measures(phi[keep], joints[keep], mask[keep]))
    joined = join_measures(measures)
    del measures
    unknown = measures_unknown(out["label"], joined, mask_all, repertoire, config)
    out["label"] = np.where(unknown, UNKNOWN_INDEX, out["label"]).astype(np.int32)
    out["label"] = two_hand_wave(out["label"], out["score"], joined.lower, mask_all, repertoire,
                                 config)
    grid_time = recording.time[0] + np.arange(t_len) / float(config.rate_hz)
    return out, grid_time


def chunk_count(t_len: int, config: SegmentationConfig, chunk_frames: int = CHUNK_FRAMES) -> int:
    """How many runs of the core :func:`segment_windowed` makes for ``t_len`` analysis frames."""
    return len(_plan(t_len, config, chunk_frames)[0])

