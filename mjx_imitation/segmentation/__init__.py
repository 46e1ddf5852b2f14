"""Motion recognition and segmentation against the robot's repertoire (paper Sec. 3, Fig. 2).

Data flow::

  Recording --resample (config.rate_hz) + hip frame--> human link postures phi_h[T, 11, 3]
    --sliding windows (window_s, hop_s)--> per window: the human period tau_m (Eq. 3, robust
      peak rule of :func:`mjx_imitation.similarity.period`, on a longer window period_window_s
      with the same centre), and for every module of the
      repertoire the best alignment and its similarity S:
        * periodic modules (walk, waves): the phase search of Eq. 4 (time warp of one robot
          cycle P onto a human period), tried at the human period tau_m AND at a small fixed
          set of speeds (human period = P / speed), the best kept: so a periodic module is
          still compared fairly when tau_m is missing (a window that is not periodic) or off;
        * non-periodic modules (stand, bow): :func:`mjx_imitation.similarity.aligned_similarity`
          (Eq. 2, best over speed and time offset: a bow is time-aligned, not compared at one
          fixed speed);
      (S here weighs links by the human's link activity in the window, config.link_weights);
      then the window's score of module m is
          score_m = S_m - activity_weight * D_m,
          D_m = min_c 1/N sum_i | relu(sigma_h,i - floor) - c relu(sigma_r,i - floor) |,
          c in config.activity_scales (people move their links more than the small robot),
      with sigma_i the RMS deviation of link i's posture from its mean (dimensionless), over the
      human window (sigma_h) and over the module's cycle / whole motion (sigma_r). Eq. 2 alone
      says which POSTURES match; D says whether the same LINKS move by about as much (standing,
      waving and walking differ mostly in which links move, and a bow starts and ends in the
      standing posture, so S alone cannot tell "standing" from "the held ends of a bow").
    --per frame--> each module's score and S are the Hann-weighted mean over the windows that
      hold the frame (a bow's score only over windows aligning the frame to its moving part,
      config.min_coverage; periodic modules barred from locally still frames, config.still_s, unless
      the pose alone picks them, config.still_margin);
      label = argmax score, or ``unknown`` where that best module does not explain the frame
      (its S below config.unknown_similarity, or a trunk / leg link of the person far from the
      module's posture, config.unknown_link_similarity; or a posture held over
      config.unknown_window_s that no module has: both forearms level, hands in front,
      config.unknown_forearm_level, or, for stand / bow, both thighs forward together,
      config.unknown_thigh_forward; or, in :func:`segment_recording`, a walk whose pelvis does
      not travel, config.unknown_walk_travel); period = the Hann-weighted mean of the
      tau_m found by those windows; phase from the nearest window (advanced to the frame).
    Every alignment grid cell is pre-computed once per call as a bank of robot postures
    (sim.sample_cycle for Eq. 4's warp, the aligned_similarity grid for non-periodic modules),
    so scoring all windows against all cells is one matrix product (tests check it equals
    sim.phase / sim.aligned_similarity cell by cell).
  then (numpy, :func:`segment_recording`): the whole-recording unknown rules
  (:mod:`mjx_imitation.segmentation.unknown_rules`: a walk without travel, a bow deeper than a
  bow or begun or ended seated, a walk or wave while both hands are held together in front); a
  wave with both hands read as the right arm's (:mod:`mjx_imitation.segmentation.two_hand_wave`);
  frames are mapped back to the source file's frames and clock; runs shorter than
  ``min_segment_s`` there are merged into a neighbour; segments (runs of ``unknown`` frames are
  segments too: nothing there is imitated).

A motion may have several modules, its styles (a via-point file's ``motion`` key: the waves
are also performed as an arm sweep in front of the body): modules are scored separately, a frame
is labelled with the motion of the best module, and a segment is a run of one motion.

Rules and defaults are in :class:`SegmentationConfig` (documented field by field). No threshold
there is fitted to a particular recording; they are physical scales (seconds, a noise floor of
link postures) chosen once.

The core is :func:`segment_arrays`, a pure function jitted with the config static and the
repertoire a pytree: it can be called under a user's own ``jax.jit`` / ``jax.vmap`` (for example
over recordings padded to one length). :func:`segment_recording` pads each recording to a length
bucket (:func:`bucket_length`) so that many files compile a handful of times, not once each.

Layers, one file each (this module is the pipeline and the public API, re-exporting the rest):

  :mod:`mjx_imitation.segmentation.config`         :class:`SegmentationConfig`, every rule and its
                                                   default
  :mod:`mjx_imitation.repertoire`                  :func:`build_repertoire` (MuJoCo C),
                                                   :class:`Repertoire`
  :mod:`mjx_imitation.segmentation.core`           the jitted core :func:`segment_arrays`
  :mod:`mjx_imitation.segmentation.unknown_rules`  numpy: the unknown rules that read the joints
                                                   or whole runs of a label
  :mod:`mjx_imitation.segmentation.two_hand_wave`  numpy: one label for a wave with both hands
  :mod:`mjx_imitation.segmentation.segments`       numpy post-processing: runs, :class:`Segment`,
                                                   :class:`SegmentationResult`
  :mod:`mjx_imitation.segmentation.windows`        a long recording in chunks of the analysis grid
                                                   (bounded memory, the labels of one pass)
  :mod:`mjx_imitation.mocap.limits`                the bounds of a recording (frames, span, clock
                                                   gaps) checked before anything is resampled
  here                                             recording -> link postures
                                                   (:func:`human_link_postures`), padding
                                                   (:func:`pad_to`, :func:`bucket_length`),
                                                   :func:`segment_recording`
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation import skeleton
from mjx_imitation.errors import RecordingTooShortError
from mjx_imitation.mocap import limits as recording_limits
from mjx_imitation.mocap.limits import RecordingLimits
from mjx_imitation.repertoire import Repertoire, build_repertoire
from mjx_imitation.segmentation import segments, windows
from mjx_imitation.segmentation.config import (NO_VOTE_INDEX, UNKNOWN, UNKNOWN_INDEX,
                                               SegmentationConfig)
from mjx_imitation.segmentation.core import (SegmentArrays, held_posture_unknown, segment_arrays,
                                             unknown_frames)
from mjx_imitation.segmentation.segments import Segment, SegmentationResult
# the function under another name: ``segmentation.two_hand_wave`` stays the submodule
from mjx_imitation.segmentation.two_hand_wave import lower_forearm
from mjx_imitation.segmentation.two_hand_wave import two_hand_wave as _two_hand_wave
from mjx_imitation.segmentation.unknown_rules import (pelvis_travel_speed, recording_unknown,
                                                      walk_without_travel)

__all__ = [
    "SegmentationConfig",
    "Repertoire",
    "SegmentArrays",
    "SegmentationResult",
    "Segment",
    "build_repertoire",
    "human_link_postures",
    "segment_arrays",
    "segment_recording",
    "bucket_length",
    "pad_to",
    "unknown_frames",
    "held_posture_unknown",
    "pelvis_travel_speed",
    "walk_without_travel",
    "UNKNOWN",
    "UNKNOWN_INDEX",
    "NO_VOTE_INDEX",
]


def human_link_postures(recording, config: SegmentationConfig | None = None, *, start: int = 0,
                        stop: int | None = None, rows: int | None = None):
    """A recording resampled to ``config.rate_hz``: (phi [T, 11, 3] float32, mask [T], resampled).

    ``mask`` is False on frames in a tracking gap (farther than ``max_gap_s`` from every source
    frame). The resampled :class:`~mjx_imitation.mocap.Recording` keeps the map to the source.
    ``start``, ``stop``: only the analysis frames start..stop-1, as the whole recording's;
    ``rows``: the postures computed on that many rows (the last frame repeated), so that
    stretches of different lengths share one compiled shape of each op.
    """
    config = config or SegmentationConfig()
    res = recording.resample(config.rate_hz, start, stop)
    joints = res.joints
    if rows is not None and rows > len(joints):
        tail = np.broadcast_to(joints[-1:], (rows - len(joints),) + joints.shape[1:])
        joints = np.concatenate([joints, tail])
    phi = np.asarray(skeleton.link_postures(jnp.asarray(joints, jnp.float32)))[: len(res)]
    src_t = recording.time
    idx = np.clip(np.searchsorted(src_t, res.time), 1, max(len(src_t) - 1, 1))
    if len(src_t) > 1:
        gap = np.minimum(np.abs(res.time - src_t[idx - 1]), np.abs(src_t[idx] - res.time))
    else:
        gap = np.zeros(len(res.time))
    mask = gap <= config.max_gap_s
    mask &= np.all(np.isfinite(phi), axis=(1, 2))
    return phi.astype(np.float32), mask, res


def bucket_length(n: int, minimum: int = 128) -> int:
    """The padded length for ``n`` frames: ``minimum`` * 2^(k/4) rounded up to a multiple of 32.

    Buckets grow by ~19 %, so padding wastes at most about a fifth and a process that segments
    many files compiles once per bucket it meets.
    """
    if n <= minimum:
        return minimum
    k = math.ceil(4 * math.log2(n / minimum) - 1e-9)
    b = int(math.ceil(minimum * 2 ** (k / 4) / 32) * 32)
    return max(b, n)


def pad_to(phi, mask, length: int):
    """Pad (phi [T, 11, 3], mask [T]) to ``length`` frames (padding: last posture, mask 0)."""
    phi = np.asarray(phi, np.float32)
    mask = np.asarray(mask, bool)
    t = phi.shape[0]
    if length < t:
        raise ValueError(f"cannot pad {t} frames to {length}")
    if length == t:
        return phi, mask
    pad = np.broadcast_to(phi[-1:], (length - t,) + phi.shape[1:])
    return np.concatenate([phi, pad]), np.concatenate([mask, np.zeros(length - t, bool)])


def segment_recording(recording, repertoire: Repertoire | None = None,
                      config: SegmentationConfig | None = None, *, gaps: str = "refuse",
                      limits: RecordingLimits | None = None,
                      chunk_frames: int | None = None) -> SegmentationResult:
    """Segment a :class:`~mjx_imitation.mocap.Recording` (convenience wrapper, numpy out).

    Resamples to ``config.rate_hz`` (:func:`human_link_postures`), pads to
    :func:`bucket_length`, runs :func:`segment_arrays`, applies the ``min_segment_s`` rule, maps
    the resampled frames back to every source frame kept by the reader (nearest in time) and
    builds the segments (:func:`mjx_imitation.segmentation.segments.build_result`). Before the
    merge, the whole-recording ``unknown`` rules
    (:func:`mjx_imitation.segmentation.unknown_rules.recording_unknown`:
    a walk whose pelvis does not travel, a bow deeper than a bow or begun or ended seated, a
    periodic label while the hands are held together in front) label their frames unknown, and
    a wave with both hands is labelled ``wave_right``
    (:func:`mjx_imitation.segmentation.two_hand_wave.two_hand_wave`). A
    clip shorter than one cycle (``config.min_cycle_s``) is labelled, with no period. Raises RecordingTooShortError
    (naming the file) when no window holds ``config.min_window_valid`` of its frames valid
    (a clip under 0.6 s at the defaults, or one that is all tracking gaps). ``repertoire``: from
    :func:`build_repertoire`, built once by a caller that segments several recordings; None
    builds one for this call.

    Bounds (``limits``, :class:`~mjx_imitation.mocap.limits.RecordingLimits`, checked before
    anything is resampled): a step of the clock longer than ``limits.max_clock_gap_s`` is a gap,
    never interpolated across: ``gaps="refuse"`` (default) raises ClockGapError, ``gaps="split"``
    segments the pieces between gaps separately and joins their results (times on the file's
    clock; a piece too short to segment gets no label, '' as in a tracking gap;
    ``SegmentationResult.pieces``); a recording (or piece) spanning more than
    ``limits.max_span_s`` raises RecordingLimitError.

    Memory: a recording of at most ``IN_MEMORY_MAX_FRAMES`` analysis frames is segmented in one
    piece, a longer one in chunks of ``chunk_frames`` (default ``CHUNK_FRAMES``) analysis frames
    (:mod:`mjx_imitation.segmentation.windows`), with the same labels and segments;
    ``chunk_frames`` given: chunks whenever the recording is longer than that.
    """
    config = config or SegmentationConfig()
    repertoire = repertoire if repertoire is not None else build_repertoire()
    parts = recording_limits.pieces(recording, limits, gaps)
    if len(parts) == 1:
        return _segment_piece(recording, repertoire, config, chunk_frames)
    results = []
    for rows in parts:
        try:
            results.append(_segment_piece(recording.take(rows), repertoire, config, chunk_frames))
        except RecordingTooShortError:
            results.append(None)
    if all(r is None for r in results):
        raise RecordingTooShortError(
            f"{recording.path}: no analysable piece: each of the {len(parts)} pieces between its "
            f"clock gaps is too short or all tracking gaps (no window with "
            f"{config.min_window_valid:.0%} valid frames)")
    return segments.join_results(recording, parts, results, repertoire)


def _segment_piece(recording, repertoire: Repertoire, config: SegmentationConfig,
                   chunk_frames: int | None) -> SegmentationResult:
    t_len = windows.grid_length(recording, config.rate_hz)
    limit = windows.IN_MEMORY_MAX_FRAMES if chunk_frames is None else chunk_frames
    if t_len > limit:
        out, grid_time = windows.segment_windowed(recording, repertoire, config,
                                                  chunk_frames or windows.CHUNK_FRAMES)
    else:
        phi, mask, res = human_link_postures(recording, config)
        t_len = len(phi)
        bucket = bucket_length(t_len)
        phi_p, mask_p = pad_to(phi, mask, bucket)
        out = jax.device_get(segment_arrays(phi_p, mask_p, repertoire, config))
        out = {k: np.asarray(v)[:t_len] for k, v in out._asdict().items()}
        # the rules that need the joints or whole runs of a label (not in the core): unknown_rules
        out["label"] = np.where(recording_unknown(out["label"], phi, res.joints, mask, repertoire,
                                                  config), UNKNOWN_INDEX, out["label"])
        out["label"] = _two_hand_wave(out["label"], out["score"], lower_forearm(phi), mask,
                                      repertoire, config)
        grid_time = res.time
    if not out["valid"].any():
        need = config.min_window_valid * config.window_s
        if recording.duration < need:
            raise RecordingTooShortError(
                f"{recording.path}: too short to segment: {recording.duration:.3f} s of frames "
                f"({len(recording)} kept), needs at least {need:g} s "
                f"({config.min_window_valid:.0%} of a {config.window_s:g} s window)"
            )
        raise RecordingTooShortError(
            f"{recording.path}: no analysable stretch: tracking gaps leave no window with "
            f"{config.min_window_valid:.0%} valid frames"
        )
    return segments.build_result(recording.path, recording.time, recording.source_frame,
                                 grid_time, out, repertoire, config)
