"""Figures (matplotlib, Agg backend): imported only by the CLI and scripts, never by the core.

:func:`plot_segmentation` draws the paper's Figs. 9 and 10 for one or more segmentations: the
label timeline, the similarity S of every repertoire module over time, and the period tau_m and
phase alpha of the periodic motions over time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

_COLOURS = ("tab:gray", "tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple",
            "tab:brown", "tab:pink", "tab:olive", "tab:cyan")  # fmt: skip


def plot_segmentation(results: Sequence, path, titles: Sequence[str] | None = None) -> Path:
    """Write a PNG with, per result (a :class:`~mjx_imitation.segmentation.SegmentationResult`),
    4 stacked panels sharing the time axis (s, file clock): labels, S per module, period, phase.
    """
    results = list(results)
    path = Path(path)
    n = len(results)
    fig, axes = plt.subplots(4 * n, 1, figsize=(11, 7.5 * n), sharex=False, squeeze=False,
                             gridspec_kw={"height_ratios": [0.6, 2, 1.2, 1.2] * n})
    axes = axes[:, 0]
    for r_i, res in enumerate(results):
        a_lab, a_s, a_p, a_ph = axes[4 * r_i: 4 * r_i + 4]
        an = res.analysis
        t = an["time"]
        names = res.repertoire
        motion_of = dict(zip(names, res.motions))
        # one colour per motion; a second style of a motion (e.g. wave_right_sweep) is drawn in
        # its motion's colour, dashed
        col = {m: _COLOURS[k % len(_COLOURS)] for k, m in enumerate(dict.fromkeys(motion_of.values()))}
        col.update({n: col[motion_of[n]] for n in names})
        dashed = {n: n != motion_of[n] for n in names}
        title = titles[r_i] if titles else Path(res.path).name
        # 1. label timeline
        for seg in res.segments:
            a_lab.axvspan(seg.start, seg.end, color=col[seg.motion], alpha=0.8)
            a_lab.text(0.5 * (seg.start + seg.end), 0.5, seg.motion, ha="center", va="center",
                       fontsize=8, clip_on=True)
        a_lab.set_yticks([])
        a_lab.set_xlim(t[0], t[-1])
        a_lab.set_title(f"{title}: motion segmentation (paper Fig. 10)")
        # 2. similarity of every module
        for k, m in enumerate(names):
            a_s.plot(t, an["s"][:, k], color=col[m], lw=1.2, label=m, ls="--" if dashed[m] else "-")
        a_s.set_ylabel("similarity S (Eq. 2)")
        a_s.legend(loc="lower right", fontsize=8, ncol=len(names))
        a_s.set_xlim(t[0], t[-1])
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
                     label="no tau_m: alignment estimate")
        a_p.plot(t, an["tau"], lw=0.6, color="k", alpha=0.4, label="tau_m (any label)")
        a_p.set_ylabel("period (s)")
        a_p.legend(loc="upper right", fontsize=7, ncol=2)
        a_p.set_xlim(t[0], t[-1])
        a_ph.set_ylabel("phase alpha (cycle)")
        a_ph.set_ylim(0, 1)
        a_ph.set_xlim(t[0], t[-1])
        a_ph.set_xlabel("time (s, file clock)")
        a_p.set_title("period and phase of periodic motions (paper Fig. 9)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
