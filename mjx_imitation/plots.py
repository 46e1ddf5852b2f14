"""Figures (matplotlib, Agg backend): imported only by the CLI and scripts, never by the core.

:func:`plot_segmentation` draws the paper's Figs. 9 and 10 for one or more segmentations: the
label timeline, the similarity S of every repertoire module over time, and the period tau_m and
phase alpha of the periodic motions over time. Colours are the motions' own
(:mod:`mjx_imitation.palette`, shared with the rerun view); legends sit to the right of the
panels, outside them, so that they cover no data.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from mjx_imitation import palette  # noqa: E402

LABEL_FONTSIZE = 8
_LABEL_PAD_PX = 4  # free pixels a label needs on each side inside its segment
_LEGEND = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0}


def _fit_label(ax, renderer, text: str, x0: float, x1: float) -> str | None:
    """The form of a segment's label that fits inside [x0, x1] (data units) on ``ax``: the
    motion's name, else its abbreviation (:func:`mjx_imitation.palette.motion_abbreviation`),
    else None (no label; the colour and the legend still say which motion it is)."""
    lo, hi = ax.get_xlim()
    x0, x1 = max(x0, lo), min(x1, hi)
    if x1 <= x0:
        return None
    width = ax.transData.transform((x1, 0.0))[0] - ax.transData.transform((x0, 0.0))[0]
    for form in dict.fromkeys((text, palette.motion_abbreviation(text))):
        probe = ax.text(0, 0, form, fontsize=LABEL_FONTSIZE)
        need = probe.get_window_extent(renderer).width + 2 * _LABEL_PAD_PX
        probe.remove()
        if need <= width:
            return form
    return None


def _label_timeline(ax, res, renderer) -> None:
    """Segments as coloured spans, each named where its name (or abbreviation) fits inside it."""
    from mjx_imitation.segmentation.segments import segment_ends

    segs = list(res.segments)
    # a segment runs from its first frame to the next frame (or the next segment's start), so
    # that adjacent segments meet
    dt = float(np.median(np.diff(res.time))) if len(res.time) > 1 else 0.0
    ends = segment_ends(segs, dt)
    for seg, end in zip(segs, ends):
        ax.axvspan(seg.start, end, color=palette.motion_rgb_float(seg.motion), alpha=0.8, lw=0)
    motions_shown = [s.motion for s in segs]
    lo, hi = ax.get_xlim()
    for seg, end in zip(segs, ends):
        form = _fit_label(ax, renderer, seg.motion, seg.start, end)
        if form is not None:
            mid = 0.5 * (max(seg.start, lo) + min(end, hi))
            ax.text(mid, 0.5, form, ha="center", va="center", fontsize=LABEL_FONTSIZE,
                    clip_on=True, gid="segment-label")
    handles = [Patch(color=palette.motion_rgb_float(m), alpha=0.8, label=m)
               for m in dict.fromkeys(motions_shown)]
    if handles:
        ax.legend(handles=handles, fontsize=7, title="motion", title_fontsize=7, **_LEGEND)


def segmentation_figure(results: Sequence, titles: Sequence[str] | None = None):
    """The matplotlib Figure of :func:`plot_segmentation` (for tests and notebooks)."""
    results = list(results)
    n = len(results)
    fig, axes = plt.subplots(4 * n, 1, figsize=(12, 7.5 * n), squeeze=False,
                             gridspec_kw={"height_ratios": [0.6, 2, 1.2, 1.2] * n})
    # a fixed layout (no layout engine): the right margin holds the legends, and the label
    # timeline can be measured against the final axes before its labels are placed
    fig.subplots_adjust(left=0.07, right=0.80, top=1 - 0.5 / (7.5 * n), bottom=0.6 / (7.5 * n),
                        hspace=0.55)
    axes = axes[:, 0]
    renderer = fig.canvas.get_renderer()
    for r_i, res in enumerate(results):
        a_lab, a_s, a_p, a_ph = axes[4 * r_i: 4 * r_i + 4]
        an = res.analysis
        t = an["time"]
        names = res.repertoire
        motion_of = dict(zip(names, res.motions))
        col = {m: palette.motion_rgb_float(motion_of[m]) for m in names}
        dashed = {m: m != motion_of[m] for m in names}  # a second style of a motion: dashed
        title = titles[r_i] if titles else Path(res.path).name
        xlim = (float(min(t[0], res.time[0])), float(max(t[-1], res.time[-1])))
        for ax in (a_lab, a_s, a_p, a_ph):
            ax.set_xlim(*xlim)
        # 1. label timeline
        a_lab.set_yticks([])
        a_lab.set_title(f"{title}: motion segmentation (paper Fig. 10)")
        _label_timeline(a_lab, res, renderer)
        # 2. similarity of every module
        for k, m in enumerate(names):
            a_s.plot(t, an["s"][:, k], color=col[m], lw=1.2, label=m, ls="--" if dashed[m] else "-")
        a_s.set_ylabel("similarity S (Eq. 2)")
        a_s.legend(fontsize=7, title="module", title_fontsize=7, **_LEGEND)
        # 3-4. period and phase of periodic labels
        lab = an["label"]
        has_tau = np.isfinite(an["tau"])
        aligned = np.zeros(len(t), bool)
        for k, m in enumerate(names):
            sel = lab == k
            if not np.any(sel & np.isfinite(an["period"])):
                continue
            a_p.plot(t, np.where(sel & has_tau, an["period"], np.nan), ".", ms=2, color=col[m],
                     label=m)
            aligned |= sel & ~has_tau & np.isfinite(an["period"])
            a_ph.plot(t, np.where(sel, an["phase"], np.nan), ".", ms=2, color=col[m], label=m)
        if aligned.any():  # no tau_m there: the best Eq. 4 warp's period, a coarse estimate
            a_p.plot(t, np.where(aligned, an["period"], np.nan), "x", ms=2.5, color="0.55",
                     label="no tau_m:\nalignment estimate")
        a_p.plot(t, an["tau"], lw=0.6, color="k", alpha=0.4, label="tau_m (any label)")
        a_p.set_ylabel("period (s)")
        a_p.legend(fontsize=7, markerscale=3, **_LEGEND)
        a_p.set_title("period and phase of periodic motions (paper Fig. 9)", fontsize=9)
        a_ph.set_ylabel("phase alpha (cycle)")
        a_ph.set_ylim(0, 1)
        a_ph.set_xlabel("time (s, file clock)")
    return fig


def plot_segmentation(results: Sequence, path, titles: Sequence[str] | None = None) -> Path:
    """Write a PNG with, per result (a :class:`~mjx_imitation.segmentation.SegmentationResult`),
    4 stacked panels sharing the time axis (s, file clock): labels, S per module, period, phase.
    The format follows the suffix (.png, .pdf, .svg); the file is written whole or not at all
    (:func:`mjx_imitation.rundir.write_bytes_atomic`).
    """
    import io

    from mjx_imitation import rundir

    path = Path(path)
    fig = segmentation_figure(results, titles)
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format=path.suffix.lstrip(".").lower() or "png", dpi=110)
    finally:
        plt.close(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    rundir.write_bytes_atomic(path, buffer.getvalue())
    return path
