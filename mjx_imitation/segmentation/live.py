"""Live segmentation: frames pushed as they arrive, each labelled a fixed latency after its frame.

:class:`LiveSegmenter` takes a stream of skeleton frames (``push(time_s, joints)``, times on
the stream's clock in s, joints [16, 3] in m, z up, as a :class:`~mjx_imitation.mocap.Recording`
holds them) and labels every frame of the analysis grid (``config.rate_hz``, frame g at
``t0 + g / rate_hz``, t0 the first frame's time: the grid of the offline pass) at its deadline,
``latency_s`` after the frame (default :data:`LATENCY_S`, 0.35 s), with what has arrived by then.

How a frame is decided (constant work per frame, whatever the stream's length):
  * Arriving frames are resampled onto the grid as :meth:`Recording.resample` does (linear
    between the two source frames around a grid time, masked farther than ``max_gap_s`` from
    both), turned into link postures (Eq. 1, a jitted per-frame function) and written into a
    ring buffer of the last ``context + hop + lag`` grid frames (context:
    :func:`mjx_imitation.segmentation.windows.context_frames`, 79 frames at the defaults; hop:
    ``config.hop_frames``; lag: ``latency_s`` in frames, 10).
  * At frame t's deadline one jitted call of the offline core
    (:func:`mjx_imitation.segmentation.core.segment_arrays`) runs on a fixed-shape array of
    ``2 context + hop`` grid frames around t (167 at the defaults), starting on the offline
    pass's window grid (a multiple of ``hop`` frames from the stream's start) so that every
    complete window is a window of the offline pass. Frames that have not arrived yet are masked,
    as tracking gaps are: windows reaching past the newest frame are scored on the part that
    has arrived (at least ``min_window_valid`` of a window), the others do not vote. Then the
    whole-recording rules (:mod:`mjx_imitation.segmentation.unknown_rules`) and the two-hand wave
    rule (:mod:`mjx_imitation.segmentation.two_hand_wave`) read the same array up to the newest
    frame. The core compiles once per (config, latency, repertoire).
  * No ``min_segment_s`` merge: a label once decided is not revised.

So in a steady motion the live labels are the offline ones; around a change of motion the live
pass sees less of what follows, and a change is found up to about a second later than offline.
Frames in the first window (``config.window_s`` after the stream's start) see fewer windows
than offline does; :func:`agreement` leaves them out.

Latency of a label (``LiveLabel.latency_s``): its decision time minus its frame's time, on the
stream's clock, plus the wall seconds of the computation that decided it. The decision time is
the frame's deadline, or the stream's end when the stream ends first (:meth:`finish`). Replaying
a recording as fast as possible (:func:`replay`) measures it so, with no sleeping; with
``realtime=True`` the replay pushes each frame when the wall clock reaches its time and the
latency is wall clock time of the decision minus wall clock time of the frame.
"""

from __future__ import annotations

import functools
import math
import time as _time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation import skeleton
from mjx_imitation.errors import ConfigError, UsageError
from mjx_imitation.repertoire import Repertoire
from mjx_imitation.segmentation import windows
from mjx_imitation.segmentation.config import NO_VOTE_INDEX, UNKNOWN, UNKNOWN_INDEX, SegmentationConfig
from mjx_imitation.segmentation.core import _segment_arrays
from mjx_imitation.segmentation.two_hand_wave import (lower_forearm, one_hand_label, two_hand_frames,
                                                      two_hand_waves)
from mjx_imitation.segmentation.unknown_rules import recording_unknown

__all__ = ["LATENCY_S", "LiveLabel", "LiveSegmenter", "LiveReplay", "replay", "agreement",
           "label_names"]

LATENCY_S = 0.35
"""Default deadline of a label after its frame (s): 10 frames at 30 Hz, leaving 0.15 s of a 0.5 s
budget for the computation (one call of the core per hop: about 60 ms on 2 CPU cores)."""


class LiveLabel(NamedTuple):
    """The label of one analysis-grid frame, as decided live.

    frame: grid index (0: the stream's first frame); time: the frame's time (s, stream clock);
    label: the motion, ``unknown``, or '' (no vote: not tracked, or too little of a window yet);
    module: the module (style) that gave it (``unknown`` / '' likewise); similarity: Eq. 2 S of
    the best module (NaN without a vote); decided_at: the decision's time on the stream clock
    (s); compute_s: wall seconds of the computation that decided it.
    """

    frame: int
    time: float
    label: str
    module: str
    similarity: float
    decided_at: float
    compute_s: float

    @property
    def latency_s(self) -> float:
        """decided_at - time + compute_s (s)."""
        return self.decided_at - self.time + self.compute_s


def _step(phi, mask, p, rep, banks, config: SegmentationConfig):
    """The per-frame step: the core on the F grid frames of ``phi`` [F, 11, 3], the label array
    [F] and the similarity [hop] and scores [hop, M] at positions ``p`` [hop] out."""
    out = _segment_arrays(phi, mask, rep, config, nearest_valid=True, banks=banks)
    return out.label, out.similarity[p], out.score[p]


step_program = jax.jit(_step, static_argnames=("config",))
"""The jitted :func:`_step`: one program per config and frame count, kept by JAX."""


_postures = jax.jit(skeleton.link_postures)  # [16, 3] float32 -> [11, 3], as the offline pass


class LiveSegmenter:
    """Labels a stream of skeleton frames, each ``latency_s`` after its frame (module docstring).

    Args:
      repertoire: from :func:`mjx_imitation.repertoire.build_repertoire`.
      config: :class:`SegmentationConfig` (default: its defaults), as the offline pass's.
      latency_s: the deadline of a label after its frame (s), >= 0; at most the core's context
        (2.6 s at the defaults). Rounded to whole grid frames for what is seen: a frame is
        decided with the grid frames up to ``latency_s`` after it.
    Use: ``push`` each frame as it arrives (returns the labels decided by then, in frame order),
    ``advance(now)`` on a clock tick without a frame, ``finish()`` at the stream's end.
    """

    def __init__(self, repertoire: Repertoire, config: SegmentationConfig | None = None,
                 latency_s: float = LATENCY_S):
        self.config = config = config or SegmentationConfig()
        self.repertoire = repertoire
        ctx = windows.context_frames(config)
        rate = float(config.rate_hz)
        if not (isinstance(latency_s, (int, float)) and math.isfinite(latency_s)
                and 0 <= latency_s <= ctx / rate):
            raise ConfigError(f"live latency must be a number of seconds in [0, {ctx / rate:.3g}], "
                              f"got {latency_s!r}")
        self.latency_s = float(latency_s)
        self._rate = rate
        self._ctx, self._hop = ctx, config.hop_frames
        self._lag = int(math.floor(latency_s * rate + 1e-9))
        self._before = -(-ctx // self._hop) * self._hop  # history before a block, whole hops
        self._ring_len = self._before + self._lag + 1
        self.frames = self._before + self._hop + ctx  # the core's fixed shape
        n = self._ring_len
        self._phi = np.zeros((n, 11, 3), np.float32)
        self._joints = np.zeros((n, len(skeleton.JOINT_NAMES), 3))
        self._mask = np.zeros(n, bool)
        self._banks = windows.bank_postures(repertoire, config)
        self._step = functools.partial(step_program, config=config)
        # compiled before the stream starts, so that no label waits for XLA
        jax.block_until_ready(self._step(self._phi[:1].repeat(self.frames, 0),
                                         np.zeros(self.frames, bool),
                                         np.arange(self._hop, dtype=np.int32), repertoire,
                                         self._banks))
        self._motions = repertoire.module_motions
        self._t0: float | None = None
        self._src: tuple[float, np.ndarray] | None = None  # the newest source frame
        self._known = -1  # the newest grid frame written
        self._next = 0  # the next grid frame to decide
        self.steps = 0  # calls of the jitted step

    # -- input ---------------------------------------------------------------------------------
    def push(self, time_s: float, joints) -> list[LiveLabel]:
        """Take one source frame (``time_s`` s, stream clock; ``joints`` [16, 3] m); return the
        labels decided by then: those whose deadline fell before this frame (with the frames
        before it), then those due at its time."""
        joints = np.asarray(joints, float)
        if joints.shape != self._joints.shape[1:]:
            raise UsageError(f"live frame: joints must have shape {self._joints.shape[1:]}, got "
                             f"{joints.shape}")
        time_s = float(time_s)
        if not math.isfinite(time_s):
            raise UsageError(f"live frame: time must be a finite number of seconds, got {time_s}")
        if self._src is not None and time_s <= self._src[0]:
            raise UsageError(f"live frame: time {time_s:.6g} s does not follow the previous "
                             f"frame's {self._src[0]:.6g} s")
        out = self._decide_due(time_s, strict=True) if self._src is not None else []
        self._ingest(time_s, joints)
        return out + self._decide_due(time_s, strict=False)

    def advance(self, now_s: float) -> list[LiveLabel]:
        """A tick of the stream's clock at ``now_s`` (s) without a frame: the labels due by then."""
        return self._decide_due(float(now_s), strict=False) if self._src is not None else []

    def finish(self) -> list[LiveLabel]:
        """The stream ended at its newest frame: every frame not yet labelled, decided now."""
        if self._src is None:
            return []
        end = self._src[0]
        out = []
        while self._next <= self._known:
            out += self._decide(self._next, end)
        return [x for x in out if x.frame <= self._known]

    # -- internals -----------------------------------------------------------------------------
    def _time(self, g: int) -> float:
        return self._t0 + g / self._rate

    def _ingest(self, t: float, joints: np.ndarray):
        if self._t0 is None:
            self._t0 = t
            self._write(0, joints, True)
            self._known = 0
        else:
            tp, jp = self._src
            last = int(math.floor((t - self._t0) * self._rate + 1e-9))
            for g in range(self._known + 1, last + 1):
                tg = self._time(g)
                w = min(max((tg - tp) / (t - tp), 0.0), 1.0)
                ok = min(abs(tg - tp), abs(t - tg)) <= self.config.max_gap_s
                self._write(g, (1.0 - w) * jp + w * joints, ok)
            self._known = max(self._known, last)
        self._src = (t, joints)

    def _write(self, g: int, joints: np.ndarray, ok: bool):
        k = g % self._ring_len
        phi = np.asarray(_postures(jnp.asarray(joints, jnp.float32)))
        self._phi[k] = phi
        self._joints[k] = joints
        self._mask[k] = bool(ok) and bool(np.all(np.isfinite(phi)))

    def _decide_due(self, now: float, strict: bool) -> list[LiveLabel]:
        out = []
        while True:
            deadline = self._time(self._next) + self.latency_s
            due = deadline < now - 1e-9 if strict else deadline <= now + 1e-9
            if not due:
                return out
            out += self._decide(self._next, deadline)

    def _decide(self, g0: int, decided_at: float) -> list[LiveLabel]:
        """Label the block of ``hop`` grid frames from ``g0`` (a multiple of hop) with one call of
        the jitted step, at ``decided_at`` (s, stream clock)."""
        started = _time.perf_counter()
        n, known, hop = self.frames, self._known, self._hop
        a = g0 - self._before  # on the offline window grid
        absf = a + np.arange(n)
        first, last = max(a, 0, known - self._ring_len + 1), known
        have = (absf >= first) & (absf <= last)
        # frames not arrived (or before the stream) repeat the nearest known one, masked
        src = np.clip(absf, first, max(last, first)) % self._ring_len
        phi = self._phi[src]
        mask = self._mask[src] & have
        p = np.arange(g0, g0 + hop) - a
        label, sim, score = jax.device_get(self._step(phi, mask, p.astype(np.int32),
                                                      self.repertoire, self._banks))
        label = np.array(label)
        lab = label[p]
        lo, hi = first - a, last - a + 1
        inside = (p >= lo) & (p < hi) & (lab >= 0)
        if inside.any():  # the whole-recording rules on the frames seen so far
            unk = recording_unknown(label[lo:hi], phi[lo:hi], self._joints[src[lo:hi]],
                                    mask[lo:hi], self.repertoire, self.config)
            at = np.clip(p - lo, 0, hi - lo - 1)
            lab = np.where(inside & unk[at], UNKNOWN_INDEX, lab)
            seen = np.where(unk, UNKNOWN_INDEX, label[lo:hi])
            both = two_hand_frames(lower_forearm(phi[lo:hi]), mask[lo:hi], self.config)
            flip = two_hand_waves(seen, both, self.repertoire)[at]
            lab = np.where(inside, one_hand_label(lab, score, flip, self.repertoire), lab)
        self._next = g0 + hop
        self.steps += 1
        names = self.repertoire.names
        compute = _time.perf_counter() - started
        out = []
        for j, k in enumerate(lab.tolist()):
            module = names[k] if k >= 0 else UNKNOWN if k == UNKNOWN_INDEX else ""
            out.append(LiveLabel(frame=g0 + j, time=self._time(g0 + j),
                                 label=self._motions[k] if k >= 0 else module, module=module,
                                 similarity=float(sim[j]) if k != NO_VOTE_INDEX else float("nan"),
                                 decided_at=float(decided_at), compute_s=compute))
        return out


class LiveReplay(NamedTuple):
    """A recording replayed through :class:`LiveSegmenter`: every grid frame's
    :class:`LiveLabel` (in frame order) and the changes of label (the first label and every
    label that differs from the previous frame's)."""

    labels: list
    changes: list

    @property
    def max_latency_s(self) -> float:
        return max((x.latency_s for x in self.labels), default=float("nan"))

    @property
    def mean_latency_s(self) -> float:
        return float(np.mean([x.latency_s for x in self.labels])) if self.labels else float("nan")


def replay(recording, repertoire: Repertoire, config: SegmentationConfig | None = None, *,
           latency_s: float = LATENCY_S, realtime: bool = False, on_change=None) -> LiveReplay:
    """Push a :class:`~mjx_imitation.mocap.Recording`'s frames, in order, through a
    :class:`LiveSegmenter` at the recording's own clock.

    ``realtime=False`` (default): as fast as possible, latency on the stream clock plus compute
    (module docstring). ``realtime=True``: each frame is pushed when the wall clock, started at
    the first frame, reaches its time, and every label's ``decided_at`` is the wall clock's
    reading (as stream time) when it was decided, so its latency is measured on the wall clock.
    ``on_change(label)``: called with each :class:`LiveLabel` that changes the label, as it is
    decided.
    """
    seg = LiveSegmenter(repertoire, config, latency_s)
    labels, changes = [], []
    t_first = float(recording.time[0])
    wall0 = _time.perf_counter()

    def take(batch):
        for x in batch:
            if realtime:  # the decision's wall-clock time, as stream time
                x = x._replace(decided_at=t_first + _time.perf_counter() - wall0, compute_s=0.0)
            if not labels or x.label != labels[-1].label:
                changes.append(x)
                if on_change is not None:
                    on_change(x)
            labels.append(x)

    for t, joints in zip(recording.time, recording.joints):
        t = float(t)
        if realtime:
            while True:  # decide on the clock's deadlines until the frame's time comes
                now = t_first + _time.perf_counter() - wall0
                if now >= t:
                    break
                take(seg.advance(now))
                _time.sleep(max(0.0, min(t - now, 1.0 / seg.config.rate_hz)))
        take(seg.push(t, joints))
    take(seg.finish())
    return LiveReplay(labels=labels, changes=changes)


def label_names(result, repertoire: Repertoire) -> np.ndarray:
    """[T] str: the offline pass's labels on the analysis grid (``result.analysis["label"]``,
    the ``min_segment_s`` merge applied) as motions, ``unknown`` or ''."""
    motions = repertoire.module_motions
    lab = np.asarray(result.analysis["label"])
    return np.array([motions[i] if i >= 0 else UNKNOWN if i == UNKNOWN_INDEX else "" for i in lab],
                    dtype=object)


def agreement(live: LiveReplay, result, repertoire: Repertoire,
              config: SegmentationConfig | None = None) -> tuple[float, int]:
    """(fraction, frames): how many live labels equal the offline pass's on the frames after the
    first window (``config.window_s`` after the first frame) where the offline pass has a label
    (a live '' there counts as a disagreement). ``result``: the
    :class:`~mjx_imitation.segmentation.segments.SegmentationResult` of
    :func:`mjx_imitation.segmentation.segment_recording` on the same recording, in one piece;
    NaN, 0 when no frame is compared."""
    config = config or SegmentationConfig()
    off = label_names(result, repertoire)
    n = min(len(off), len(live.labels))
    got = np.array([x.label for x in live.labels[:n]], dtype=object)
    sel = (np.arange(n) >= config.window_frames) & (off[:n] != "")
    if not sel.any():
        return float("nan"), 0
    return float(np.mean(got[sel] == off[:n][sel])), int(sel.sum())
