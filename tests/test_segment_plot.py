"""The segmentation figure (mjx_imitation.plots) and the motion palette shared with rerun.

The figure is drawn from a hand-made SegmentationResult (no segmentation run): a 0.3 s stand
between long walks, an unknown stretch, and a segment at the very start of the axis, where a
centred label could be clipped ("stand" drawn as "and").
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from mjx_imitation import palette, plots
from mjx_imitation import segmentation as sg

NAMES = ("stand", "walk", "bow", "wave_right", "wave_left", "wave_left_sweep", "wave_right_sweep")
MOTIONS = ("stand", "walk", "bow", "wave_right", "wave_left", "wave_left", "wave_right")


def _result(spans) -> sg.SegmentationResult:
    """A result at 30 Hz whose segments are ``spans`` [(motion, start_s, end_s)]."""
    t = np.arange(0, spans[-1][2] + 1e-9, 1 / 30)
    label_i = np.zeros(len(t), int)
    segs = []
    for motion, a, b in spans:
        sel = (t >= a - 1e-9) & (t <= b + 1e-9)
        label_i[sel] = NAMES.index(motion) if motion != sg.UNKNOWN else sg.UNKNOWN_INDEX
        per = 1.1 if motion == "walk" else None
        segs.append(sg.Segment(motion=motion, start=a, end=b, similarity=0.8, period=per,
                               phase=0.0 if per else None))
    s = np.full((len(t), len(NAMES)), 0.4)
    s[label_i >= 0, label_i[label_i >= 0]] = 0.9
    walk = label_i == 1
    period = np.where(walk, 1.1, np.nan)
    analysis = {"time": t, "label": label_i, "s": s, "period": period,
                "phase": np.where(walk, (t / 1.1) % 1, np.nan),
                "tau": np.where(walk & (t > 2), 1.1, np.nan)}
    labels = np.array([sg.UNKNOWN if i == sg.UNKNOWN_INDEX else MOTIONS[i] for i in label_i],
                      dtype=object)
    return sg.SegmentationResult(
        path="hand-made.csv", repertoire=NAMES, motions=MOTIONS, time=t,
        source_frame=np.arange(len(t)), label=labels, similarity=s.max(1), scores=s,
        period=period, phase=analysis["phase"], segments=tuple(segs), analysis=analysis)


SPANS = [("stand", 0.0, 0.3), ("walk", 0.33, 4.0), ("stand", 4.03, 4.3), ("walk", 4.33, 8.0),
         (sg.UNKNOWN, 8.03, 10.0), ("wave_right", 10.03, 14.0)]


def test_palette_is_one_colour_per_motion():
    stock = ["stand", "walk", "bow", "wave_right", "wave_left"]
    assert len({palette.motion_rgb(m) for m in stock + [sg.UNKNOWN]}) == 6
    assert palette.motion_rgb(sg.UNKNOWN) == palette.UNKNOWN_RGB
    r, g, b = palette.UNKNOWN_RGB
    assert r == g == b  # grey
    # a motion of a user's via-point file: a stable colour (one of the remaining ones, picked by
    # the CRC-32 of its name: crc32(b"kick") % 8 = 5), not the grey of unknown
    kick = palette._OTHER_RGB[zlib.crc32(b"kick") % len(palette._OTHER_RGB)]
    assert palette.motion_rgb("kick") == kick == (255, 187, 120) != palette.UNKNOWN_RGB
    assert palette.motion_rgb_float("walk") == pytest.approx(tuple(c / 255 for c in
                                                                   palette.MOTION_RGB["walk"]))
    assert palette.motion_abbreviation("wave_right") == "WR"
    assert palette.motion_abbreviation("stand") == "S"
    assert palette.motion_abbreviation(sg.UNKNOWN) == "?"


def test_labels_fit_their_segments_and_legends_cover_no_panel(tmp_path):
    import matplotlib.pyplot as plt

    res = _result(SPANS)
    fig = plots.segmentation_figure([res])
    try:
        renderer = fig.canvas.get_renderer()
        a_lab, a_s, a_p, a_ph = fig.axes[:4]
        texts = [t for t in a_lab.texts if t.get_gid() == "segment-label"]
        segs = list(res.segments)
        drawn = [(s, n.start) for s, n in zip(segs, segs[1:])] + [(segs[-1], segs[-1].end + 1 / 30)]
        by_motion = {}
        for txt in texts:
            box = txt.get_window_extent(renderer)
            x = txt.get_position()[0]
            seg, end = next((s, e) for s, e in drawn if s.start <= x <= e)
            x0 = a_lab.transData.transform((seg.start, 0))[0]
            x1 = a_lab.transData.transform((end, 0))[0]
            assert x0 <= box.x0 and box.x1 <= x1, (txt.get_text(), box, x0, x1)
            ax_box = a_lab.get_window_extent(renderer)
            assert ax_box.x0 <= box.x0 and box.x1 <= ax_box.x1
            by_motion.setdefault(seg.motion, []).append(txt.get_text())
        # long segments carry their full name; the 0.3 s stands carry no clipped one
        assert by_motion["walk"] == ["walk", "walk"]
        assert by_motion[sg.UNKNOWN] == [sg.UNKNOWN]
        assert by_motion["wave_right"] == ["wave_right"]
        assert all(t in ("stand", "S") for t in by_motion.get("stand", []))
        # the spans carry the motions' colours (unknown grey)
        spans = [p for p in a_lab.patches]
        colours = {tuple(np.round(p.get_facecolor()[:3], 3)) for p in spans}
        assert tuple(np.round(palette.motion_rgb_float(sg.UNKNOWN), 3)) in colours
        assert tuple(np.round(palette.motion_rgb_float("walk"), 3)) in colours
        # every legend lies outside every panel
        panels = [ax.get_window_extent(renderer) for ax in fig.axes]
        legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
        assert len(legends) == 3  # motions, modules, period
        for leg in legends:
            lb = leg.get_window_extent(renderer)
            for pb in panels:
                assert not lb.overlaps(pb), (lb, pb)
            assert lb.x1 <= fig.bbox.x1 + 1
        legend_labels = [t.get_text() for t in a_lab.get_legend().get_texts()]
        assert legend_labels == ["stand", "walk", sg.UNKNOWN, "wave_right"]
    finally:
        plt.close(fig)
    out = plots.plot_segmentation([res], tmp_path / "seg.png")
    assert out.stat().st_size > 10_000
