"""Post-processing of the segmentation (numpy): runs, the minimum duration, segments, the result.

The jitted core (:mod:`mjx_imitation.segmentation.core`) labels the frames of a regular analysis
grid; :func:`build_result` maps the grid back onto the recording's own frames and clock, merges
runs shorter than ``config.min_segment_s`` there into a neighbour (:func:`merge_short_runs`:
measured on the file's clock, as the segments are) and cuts the frames into
:class:`Segment` runs of one motion, with their similarity, period (and where it comes from) and
phase. :class:`SegmentationResult` holds it all and writes the JSON of ``mjx-imitation segment``.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import json
import math

import numpy as np

from mjx_imitation.repertoire import Repertoire
from mjx_imitation.segmentation.config import NO_VOTE_INDEX, UNKNOWN, UNKNOWN_INDEX, SegmentationConfig

__all__ = ["Segment", "SegmentationResult", "FrameRows", "build_result", "dumps", "join_results",
           "merge_short_runs", "segment_ends"]


@dataclasses.dataclass(frozen=True)
class Segment:
    """A run of one motion (the label), or of ``unknown`` frames.

    start, end: s on the file's clock, the run's first and last frame. similarity: mean S (of
    the best module, for an unknown run). period: mean period (s); phase: the module's cycle
    phase at the first frame that module labels; both None for a non-periodic motion and for
    ``unknown``; period None also in a recording shorter than one cycle
    (``SegmentationConfig.min_cycle_s``). module: the repertoire entry (a style of the
    motion; the same as ``motion`` unless a via-point file names another motion; when several
    styles label parts of the run, the one labelling most frames). period_source: where the
    period comes from, "autocorrelation" (tau_m, Eq. 3, found on some frames of the run) or
    "alignment" (no tau_m anywhere in the run: the human period of the best Eq. 4 time warp, on
    the coarse grid of candidate speeds; an estimate, not a measurement); None if not periodic.
    """

    motion: str
    start: float
    end: float
    similarity: float
    period: float | None
    phase: float | None
    module: str = ""
    period_source: str | None = None

    def __post_init__(self):
        if not self.module:  # one style per motion: the module is the motion
            object.__setattr__(self, "module", self.motion)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def segment_ends(segments, frame_dt: float) -> list[float]:
    """Where each segment's span ends on a time axis (a plot's bar, a replay): one frame
    (``frame_dt``) past its last frame, or at the next segment's start if that is sooner, so that
    adjacent segments meet. A segment that the next one overlaps (the next starts before this
    one's last frame) keeps its end + ``frame_dt``."""
    segs = list(segments)
    ends = [min(s.end + frame_dt, n.start) if n.start >= s.end else s.end + frame_dt
            for s, n in zip(segs, segs[1:])]
    return ends + ([segs[-1].end + frame_dt] if segs else [])


@dataclasses.dataclass(frozen=True, eq=False)
class SegmentationResult:
    """Segmentation of one recording, per kept source frame.

    Attributes:
      path: the recording's file.
      repertoire: module names (the order of ``scores`` columns).
      motions: the motion (label) each module performs, in ``repertoire`` order.
      time: [F] s, the source frames' times (file clock). source_frame: [F] their frame numbers.
      label: [F] str, the motion, ``unknown`` where no module explains the frame, or '' where
        no window voted (e.g. in a long tracking gap).
      module: [F] str, the module (style) that gave the label (``unknown``, '' likewise).
      similarity: [F] Eq. 2 S of the label, of the best module on unknown frames (NaN without
        a vote).
      scores: [F, M] S of every module; period, phase: [F] (NaN if not periodic).
      segments: contiguous runs (:class:`Segment`).
      analysis: the resampled-grid arrays (time, label index (UNKNOWN_INDEX: unknown),
        raw_label, score [T, M], s, period, phase, tau, valid) for plots.
      pieces: ((start, end) s, ...), the stretches between the recording's clock gaps when it was
        split there and segmented piece by piece (:func:`join_results`); () for one piece.
    """

    path: str
    repertoire: tuple[str, ...]
    time: np.ndarray
    source_frame: np.ndarray
    label: np.ndarray
    similarity: np.ndarray
    scores: np.ndarray
    period: np.ndarray
    phase: np.ndarray
    segments: tuple[Segment, ...]
    analysis: dict
    motions: tuple[str, ...] = ()
    module: np.ndarray | None = None
    pieces: tuple[tuple[float, float], ...] = ()

    def __post_init__(self):  # one style per motion unless told: modules are the motions
        if not self.motions:
            object.__setattr__(self, "motions", tuple(self.repertoire))
        if self.module is None:
            object.__setattr__(self, "module", np.asarray(self.label, dtype=object).copy())

    def to_json(self, frames: bool = True) -> dict:
        """``{"frames": [{time, label, similarity}], "segments": [...], "repertoire": [...],
        "motion_of": {module: motion}}``, and ``"pieces": [{start, end}]`` when the recording
        was split at clock gaps. ``frames=False``: "frames" is a :class:`FrameRows` of the same
        rows, which :func:`dumps` writes as that list without making it (a long recording's
        million frame objects)."""
        rows = FrameRows(self.time, self.label, self.similarity)
        doc = {
            "frames": rows.to_list() if frames else rows,
            "segments": [s.to_json() for s in self.segments],
            "repertoire": list(self.repertoire),
            "motion_of": dict(zip(self.repertoire, self.motions)),
        }
        if len(self.pieces) > 1:
            doc["pieces"] = [{"start": _num(a), "end": _num(b)} for a, b in self.pieces]
        return doc


def _num(x):
    x = float(x)
    return round(x, 6) if math.isfinite(x) else None


class FrameRows:
    """The per-frame rows of :meth:`SegmentationResult.to_json` (time [F] s, label [F] str,
    similarity [F]) kept as arrays: :func:`dumps` writes them as ``[{time, label, similarity}]``,
    exactly as ``json.dumps`` writes that list, without making a dict per frame."""

    def __init__(self, time, label, similarity):
        self.time, self.label, self.similarity = time, label, similarity

    def __len__(self) -> int:
        return len(self.time)

    def to_list(self) -> list[dict]:
        return [{"time": _num(t), "label": (str(lab) or None), "similarity": _num(s)}
                for t, lab, s in zip(self.time, self.label, self.similarity)]

    def json_pieces(self, level: int, indent: int) -> list[str]:
        """The list as ``json.dumps(self.to_list(), indent=indent)`` writes it nested ``level``
        deep (from ``[`` to ``]``), in pieces of _ROWS_PER_PIECE rows: joined, that text."""
        if not len(self):
            return ["[]"]
        pad = " " * (indent * (level + 1))
        inner = " " * (indent * (level + 2))
        names = {lab: json.dumps(str(lab) or None) for lab in dict.fromkeys(self.label)}
        row = (pad + "{\n" + inner + '"time": %s,\n' + inner + '"label": %s,\n' + inner
               + '"similarity": %s\n' + pad + "}")
        out = ["[\n"]
        for a in range(0, len(self), _ROWS_PER_PIECE):
            b = a + _ROWS_PER_PIECE
            if a:
                out.append(",\n")
            out.append(",\n".join(row % r for r in zip(
                _json_numbers(self.time[a:b]), map(names.__getitem__, self.label[a:b]),
                _json_numbers(self.similarity[a:b]))))
        out.append("\n" + " " * (indent * level) + "]")
        return out


_ROWS_PER_PIECE = 1 << 16  # so that a million rows are never a million strings at once


def _json_numbers(x) -> list[str]:
    """[F] numbers as json writes :func:`_num` of each: ``repr(round(v, 6))``, ``null`` where
    not finite."""
    x = np.asarray(x, np.float64)
    finite = np.isfinite(x)
    if finite.all():
        return list(map(float.__repr__, map(round, x.tolist(), itertools.repeat(6, len(x)))))
    return [float.__repr__(round(v, 6)) if ok else "null" for v, ok in zip(x.tolist(), finite.tolist())]


def _key(k) -> str:
    """A dict key as json writes it (non-string keys become their JSON text)."""
    return k if isinstance(k, str) else next(iter(json.loads(json.dumps({k: 0}))))


def dumps(obj, indent: int = 2, end: str = "") -> str:
    """``json.dumps(obj, indent=indent) + end``, where ``obj`` may hold :class:`FrameRows`
    (written as their list): the same text, made in the time and memory of the text itself."""
    out: list[str] = []

    def enc(o, level):
        if isinstance(o, FrameRows):
            out.extend(o.json_pieces(level, indent))
        elif isinstance(o, (dict, list, tuple)) and o:
            pad = "\n" + " " * (indent * (level + 1))
            items = o.items() if isinstance(o, dict) else o
            out.append("{" if isinstance(o, dict) else "[")
            for i, item in enumerate(items):
                out.append(("," if i else "") + pad)
                if isinstance(o, dict):
                    out.append(json.dumps(_key(item[0])) + ": ")
                    item = item[1]
                enc(item, level + 1)
            out.append("\n" + " " * (indent * level) + ("}" if isinstance(o, dict) else "]"))
        else:
            out.append(json.dumps(o, indent=indent))

    enc(obj, 0)
    out.append(end)
    return "".join(out)


def merge_short_runs(label, score, frame_of, time, min_s: float):
    """[T] int32: ``label`` with every run of one label shorter than ``min_s`` merged into a
    neighbouring run, shortest first (the ``min_segment_s`` rule).

    Args:
      label: [T] the core's label indices on the analysis grid (module index, UNKNOWN_INDEX,
        NO_VOTE_INDEX); score: [T, M] every module's score (NaN where it may not label a frame).
      frame_of: [F] int, the grid frame each source frame is mapped to (nondecreasing);
        time: [F] s, the source frames' times (file clock); min_s: the shortest run kept (s).
    A run is a stretch of grid frames of one module (a style of a motion) or of ``unknown``;
    its duration is from the first to the last source frame mapped into it (0 when none is),
    so a run is judged on the file's own clock, as its segment is, not on the grid. A segment
    (a run of one motion: one or more module runs) then lasts at least ``min_s``. Merging short
    style runs, not only motion runs, also cleans a change of motion, where the core often
    labels a few frames with the other style of the motion that ends.
    The short run joins the neighbour whose module has the higher mean score over it, provided
    that it may label at least half of the run (finite score); an unknown neighbour takes the
    run only where no neighbouring module may; frames without a vote (NO_VOTE_INDEX) are no
    neighbour, so a short run between two tracking gaps, or a whole recording shorter than
    ``min_s``, stays. The joined run (with the run past the short one, when it has the same
    label) is measured again.
    """
    label = np.asarray(label).astype(np.int32)
    t_len = len(label)
    if t_len == 0:
        return label
    frame_of = np.clip(np.asarray(frame_of, int), 0, t_len - 1)
    time = np.asarray(time, float)
    first = np.full(t_len, np.inf)
    last = np.full(t_len, -np.inf)
    np.minimum.at(first, frame_of, time)
    np.maximum.at(last, frame_of, time)
    runs = _runs(label)
    n = len(runs)
    start = np.array([r[0] for r in runs])
    stop = np.array([r[1] for r in runs])
    kind = np.where(label[start] == NO_VOTE_INDEX, -1, 1)  # 1: labelled (a module or unknown)
    t_first = np.array([first[a:b].min() for a, b in runs])
    t_last = np.array([last[a:b].max() for a, b in runs])
    prev = np.arange(n) - 1
    nxt = np.arange(n) + 1
    nxt[-1] = -1
    alive = np.ones(n, bool)

    def duration(r) -> float:  # to the microsecond: equal runs are equal, and the earlier goes first
        return round(float(t_last[r] - t_first[r]), 6) if np.isfinite(t_first[r]) else 0.0

    heap = [(duration(r), int(start[r]), r) for r in range(n) if kind[r] > 0]
    heapq.heapify(heap)

    def rank(k, a, b):  # (eligible module: 1 / unknown: 0 / module not eligible: -1, mean score)
        if k == UNKNOWN_INDEX:
            return (0, 0.0)
        v = np.asarray(score[a:b, k], float)
        v = v[np.isfinite(v)]
        return (1, float(v.mean())) if len(v) and len(v) * 2 >= b - a else (-1, 0.0)

    def join(r, o):  # run o (a neighbour of r) absorbed into run r
        start[r], stop[r] = min(start[r], start[o]), max(stop[r], stop[o])
        t_first[r], t_last[r] = min(t_first[r], t_first[o]), max(t_last[r], t_last[o])
        alive[o] = False
        if o == prev[r]:
            prev[r] = prev[o]
            if prev[r] >= 0:
                nxt[prev[r]] = r
        else:
            nxt[r] = nxt[o]
            if nxt[r] >= 0:
                prev[nxt[r]] = r

    while heap:
        d, a0, r = heapq.heappop(heap)
        if not alive[r] or a0 != start[r] or d != duration(r):
            continue  # superseded by a later entry of the same run
        if d >= min_s - 1e-6:  # (a clock's times are rounded: 15 frames at 30 Hz are 0.5 s)
            break
        a, b = int(start[r]), int(stop[r])
        cands = [(int(label[a - 1]), p) for p in [prev[r]] if p >= 0 and kind[p] > 0]
        cands += [(int(label[b]), q) for q in [nxt[r]] if q >= 0 and kind[q] > 0]
        if not cands:
            continue  # no labelled neighbour: the run stays
        best, into = max(cands, key=lambda c: rank(c[0], a, b))
        label[a:b] = best
        join(into, r)
        for o in (prev[into], nxt[into]):
            if o >= 0 and label[start[o]] == best:  # the run past the short one, of that label
                join(into, o)
        heapq.heappush(heap, (duration(into), int(start[into]), into))
    return label


def _runs(label: np.ndarray) -> list[tuple[int, int]]:
    if len(label) == 0:
        return []
    cut = np.flatnonzero(np.diff(label) != 0) + 1
    edges = np.concatenate([[0], cut, [len(label)]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def build_result(path, time, source_frame, grid_time, out: dict, repertoire: Repertoire,
                 config: SegmentationConfig) -> SegmentationResult:
    """The per-frame output of the core, made into labels, segments and source-frame arrays.

    Args:
      path: the recording's file (kept in the result).
      time: [F] s, the source frames' times (file clock); source_frame: [F] their numbers.
      grid_time: [T] s, the analysis grid (``config.rate_hz``) the core ran on.
      out: the core's :class:`~mjx_imitation.segmentation.core.SegmentArrays` as numpy arrays,
        cut to T frames (``{field: array}``).
      repertoire, config: those the core ran with.
    Maps every source frame to the nearest grid frame, applies the ``min_segment_s`` rule
    (:func:`merge_short_runs`: to the grid labels, each run measured by the source frames
    mapped into it) and cuts the frames into segments, one per run of one motion (any of its
    styles).
    """
    time = np.asarray(time)
    t_len = len(grid_time)
    names = repertoire.names
    # map back: each source frame -> the nearest resampled frame
    k = np.clip(np.round((time - grid_time[0]) * config.rate_hz).astype(int), 0,
                t_len - 1)
    lab = merge_short_runs(out["label"], out["score"], k, time, config.min_segment_s)
    f_lab_i = lab[k]
    motion_of = repertoire.module_motions

    def name_of(i, of):  # a label index -> module / motion name ('' without a vote)
        return of[i] if i >= 0 else UNKNOWN if i == UNKNOWN_INDEX else ""

    f_module = np.array([name_of(i, names) for i in f_lab_i], dtype=object)
    f_label = np.array([name_of(i, motion_of) for i in f_lab_i], dtype=object)
    lab0 = np.maximum(lab, 0)
    # S of the label; on unknown frames S of the best module, which was not similar enough
    s_lab = np.where(lab >= 0, np.take_along_axis(out["s"], lab0[:, None], 1)[:, 0],
                     np.where(lab == UNKNOWN_INDEX, out["similarity"], np.nan))
    periodic = np.array(repertoire.periodic)
    per_ok = (lab >= 0) & periodic[lab0]
    # period/phase of the (possibly relabelled) module: tau_m, else nan; phase only if unchanged
    period = np.where(per_ok, np.where(np.isfinite(out["tau"]), out["tau"], out["period"]), np.nan)
    phase = np.where(per_ok & (lab == out["label"]), out["phase"], np.nan)
    f_sim = s_lab[k]
    f_period = period[k]
    f_tau = np.where(per_ok, out["tau"], np.nan)[k]  # tau_m (Eq. 3) alone, NaN where none
    f_phase = phase[k]
    # less than one cycle of the slowest loop cannot show a period: labelled, period null
    one_cycle = len(time) > 0 and float(time[-1] - time[0]) >= config.min_cycle_s
    segments = []
    motion_idx = {m: j for j, m in enumerate(dict.fromkeys(motion_of + (UNKNOWN,)))}
    f_motion_i = np.array([motion_idx[n] if n else -1 for n in f_label], int)  # '' = no vote
    for a, b in _runs(f_motion_i):  # one segment per run of one MOTION (any of its styles)
        if f_motion_i[a] < 0:
            continue
        start, end, sim_run = float(time[a]), float(time[b - 1]), float(np.nanmean(f_sim[a:b]))
        if f_lab_i[a] == UNKNOWN_INDEX:
            segments.append(Segment(motion=UNKNOWN, module=UNKNOWN, start=start, end=end,
                                    similarity=sim_run, period=None, phase=None))
            continue
        mods, counts = np.unique(f_lab_i[a:b], return_counts=True)
        i = int(mods[np.argmax(counts)])  # the style that labels most of the run
        # the period: the mean tau_m (Eq. 3) over the frames that have one; only when no frame
        # of the run has one, the human period of the best Eq. 4 alignment (a coarse grid),
        # flagged by period_source so that nobody takes it for a measurement
        tau_run = f_tau[a:b]
        if np.isfinite(tau_run).any():
            p, source = tau_run, "autocorrelation"
        else:
            p, source = f_period[a:b], "alignment"
        ph = np.where(f_lab_i[a:b] == i, f_phase[a:b], np.nan)  # phase of that module's cycle
        has_period = bool(periodic[i] and one_cycle and np.isfinite(p).any())
        segments.append(
            Segment(
                motion=motion_of[i],
                module=names[i],
                start=start,
                end=end,
                similarity=sim_run,
                period=(float(np.nanmean(p)) if has_period else None),
                phase=(float(ph[np.isfinite(ph)][0]) if periodic[i] and np.isfinite(ph).any()
                       else None),
                period_source=(source if has_period else None),
            )
        )
    analysis = {
        "time": grid_time, "label": lab, "raw_label": out["label"], "score": out["score"],
        "s": out["s"], "period": period, "phase": phase, "tau": out["tau"],
        "valid": out["valid"],
    }  # fmt: skip
    return SegmentationResult(
        path=path, repertoire=names, time=time, source_frame=np.asarray(source_frame),
        label=f_label, module=f_module, motions=motion_of, similarity=f_sim,
        scores=out["s"][k], period=f_period, phase=f_phase, segments=tuple(segments),
        analysis=analysis,
    )  # fmt: skip


def join_results(recording, parts, results, repertoire: Repertoire) -> SegmentationResult:
    """One result of a recording segmented piece by piece (the stretches between its clock gaps).

    Args:
      recording: the whole recording; parts: the row slices of its pieces, in order;
      results: each piece's :class:`SegmentationResult`, or None for a piece that could not be
        segmented (too short): its frames get no label ('', similarity and scores NaN), as in a
        tracking gap.
    The per-frame arrays and the segments are the pieces' in order (no segment spans a gap); the
    analysis arrays are the pieces' grids one after the other, with one row of no vote (NaN,
    NO_VOTE_INDEX, not valid) in the middle of each gap, so that a plot draws nothing across it.
    """
    names = repertoire.names
    num_mod = len(names)

    def piece(res, rows):
        if res is not None:
            return res
        n = rows.stop - rows.start
        empty = np.full(n, "", dtype=object)
        nan = np.full(n, np.nan)
        return SegmentationResult(
            path=recording.path, repertoire=names, time=recording.time[rows],
            source_frame=recording.source_frame[rows], label=empty, module=empty.copy(),
            motions=repertoire.module_motions, similarity=nan, scores=np.full((n, num_mod), np.nan),
            period=nan, phase=nan, segments=(), analysis={})  # fmt: skip

    full = [piece(r, rows) for r, rows in zip(results, parts)]
    cat = lambda name: np.concatenate([getattr(r, name) for r in full])  # noqa: E731
    time = np.asarray(recording.time)
    done = [(r, rows) for r, rows in zip(results, parts) if r is not None]
    analysis = {}
    for k, first in done[0][0].analysis.items():
        first = np.asarray(first)
        fill = (np.nan if first.dtype.kind == "f" else False if first.dtype.kind == "b"
                else NO_VOTE_INDEX)
        pieces_k = []
        for i, (r, rows) in enumerate(done):
            if i:  # the gap before this piece
                gap = 0.5 * (time[done[i - 1][1].stop - 1] + time[rows.start]) if k == "time" else fill
                pieces_k.append(np.full((1,) + first.shape[1:], gap, first.dtype))
            pieces_k.append(np.asarray(r.analysis[k]))
        analysis[k] = np.concatenate(pieces_k)
    return SegmentationResult(
        path=recording.path, repertoire=names, time=time, source_frame=np.asarray(recording.source_frame),
        label=cat("label"), module=cat("module"), motions=repertoire.module_motions,
        similarity=cat("similarity"), scores=cat("scores"), period=cat("period"), phase=cat("phase"),
        segments=tuple(seg for r in full for seg in r.segments), analysis=analysis,
        pieces=tuple((float(time[rows.start]), float(time[rows.stop - 1])) for rows in parts),
    )  # fmt: skip
