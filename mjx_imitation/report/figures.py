"""The figures of the learning report (matplotlib): Figs. 11-14, the summary and learning figures.

``curve_figure`` draws one of the paper's Figs. 11-14 as small multiples (a panel per w_S with its
fall-penalty control, one for the baseline), ``summary_figure`` the end-of-learning values against
w_S with 95 % t-intervals, ``learning_figure`` the learning signal per update as heatmaps, and
``draw_figures`` writes them all as PNGs. They draw an
:class:`mjx_imitation.report.analysis.Analysis`. Matplotlib is imported inside the drawing
functions (Agg canvas, no pyplot state).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mjx_imitation.report.stats import _nanmean, band, t_interval
from mjx_imitation.report.text import _kind_label
from mjx_imitation.rundir.results import CURVES, Curve

if TYPE_CHECKING:
    from mjx_imitation.report.analysis import Analysis, Group

__all__ = ["SUMMARY_FIGURE", "LEARNING_FIGURE", "FIGURES", "curve_figure", "summary_figure", "learning_figure",
           "draw_figures"]

SUMMARY_FIGURE = "fig_summary.png"
LEARNING_FIGURE = "fig_learning.png"
FIGURES = {c.key: c.figure for c in CURVES} | {"summary": SUMMARY_FIGURE, "learning": LEARNING_FIGURE}


_ROLE_COLOUR = {"proposed": "tab:blue", "control": "tab:orange", "baseline": "black"}


def _panels(a: Analysis) -> list[tuple[Group, Group | None]]:
    """One panel per w_S with its control, then the controls without a w_S group, the baseline."""
    panels = [(g, a.weight(g.w_s, "control")) for g in a.proposed]
    shown = {id(c) for _, c in panels if c is not None}
    panels += [(c, None) for c in a.controls if id(c) not in shown]
    if a.baseline is not None:
        panels.append((a.baseline, None))
    return panels


def _grid(fig, n: int, sharey: bool = True):
    ncols = min(4, max(n, 1))
    nrows = math.ceil(max(n, 1) / ncols)
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=sharey, squeeze=False)
    flat = list(axes.flat)
    for k, ax in enumerate(flat[n:], start=n):
        ax.set_visible(False)
        if k - ncols >= 0:  # the panel above keeps its x tick labels
            flat[k - ncols].xaxis.set_tick_params(labelbottom=True)
    return flat[:max(n, 1)]


def _draw_group(ax, a: Analysis, c: Curve, g: Group, x, values) -> None:
    from matplotlib.ticker import MaxNLocator

    idx = np.asarray(g.rows, int)
    m, lo, hi = band(values[idx], c.lower, c.upper)
    colour = _ROLE_COLOUR[g.kind]
    ls = "--" if g.control else "-"
    ax.plot(x, m, color=colour, ls=ls, lw=1.6, marker="o" if len(x) <= 4 else None, ms=3)
    if len(idx) > 1:
        ax.fill_between(x, lo, hi, color=colour, alpha=0.18, lw=0)
    if c.key != "falls_per_trial" and a.finished and len(x):
        ax.plot(x[-1:], m[-1:], color=colour, marker="D", ms=5, ls="none")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def curve_figure(a: Analysis, c: Curve):
    """One of Figs. 11-14 as small multiples: a panel per w_S (with its control), the baseline."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    panels = _panels(a)
    ncols = min(4, max(len(panels), 1))
    nrows = math.ceil(max(len(panels), 1) / ncols)
    fig = Figure(figsize=(max(3.1 * ncols + 0.6, 7.0), 2.3 * nrows + 1.5), layout="constrained")
    axes = _grid(fig, len(panels))
    x, values = a.curve(c.key)
    ylabel = c.ylabel if c.key != "similarity" else f"S_m ({_kind_label(a.similarity_kind)}; dimensionless)"
    for ax, (g, ctl) in zip(axes, panels):
        if not len(x):
            ax.text(0.5, 0.5, "no learning update completed yet", ha="center", va="center",
                    transform=ax.transAxes, fontsize=8)
        else:
            _draw_group(ax, a, c, g, x, values)
            if ctl is not None:
                _draw_group(ax, a, c, ctl, x, values)
        ax.set_title(g.label + ("  vs  its control" if ctl is not None else ""), fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
    if c.key == "falls_per_trial":
        axes[0].set_ylim(bottom=0.0)
    xlabel = "learning update u" + ("" if c.key == "falls_per_trial" or not a.finished else
                                    f"\n(u = {a.num_updates}: the final via-points)")
    for col in range(ncols):  # under the lowest panel of each column
        axes[max(k for k in range(len(axes)) if k % ncols == col)].set_xlabel(xlabel, fontsize=8)
    fig.supylabel(ylabel, fontsize=9)
    handles = [Line2D([], [], color=_ROLE_COLOUR["proposed"], label="w_S group, mean over runs"),
               Patch(color=_ROLE_COLOUR["proposed"], alpha=0.18, label="±1 std over runs (clipped)")]
    if a.controls:
        handles.append(Line2D([], [], color=_ROLE_COLOUR["control"], ls="--",
                              label="fall-penalty control"))
    if a.baseline is not None:
        handles.append(Line2D([], [], color=_ROLE_COLOUR["baseline"], label="baseline"))
    if c.key != "falls_per_trial" and a.finished:
        handles.append(Line2D([], [], color="grey", marker="D", ls="none", label="final trial"))
    fig.suptitle(c.title, fontsize=10)
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 3 if ncols < 3 else 5),
               fontsize=8, frameon=False)
    if len(x):
        axes[0].set_xlim(-0.02 * max(x[-1], 1), x[-1] + 0.02 * max(x[-1], 1))
    return fig


_SUMMARY = (("distance", "final distance D (m)", None, None),
            ("falls_per_trial", "falls per perturbed trial\nduring learning", 0.0, 1.0),
            ("similarity", "final S_m", None, 1.0))


def summary_figure(a: Analysis):
    """End-of-learning distance, falls per trial and S_m against w_S (95 % t-intervals over runs)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 3.9), layout="constrained")
    axes = fig.subplots(1, 3)
    ws = [g.w_s for g in a.proposed + a.controls if math.isfinite(g.w_s)] or [0.0, 1.0]
    span = max(max(ws) - min(ws), 0.5)
    x_base = max(ws) + 0.18 * span
    offset = 0.012 * span

    def series(ax, groups, xs, name, lo, hi, **style):
        pts = [(x, *t_interval(g.values(name))) for g, x in zip(groups, xs)]
        pts = [p for p in pts if math.isfinite(p[1])]
        if not pts:
            return
        x = np.array([p[0] for p in pts])
        m = np.array([p[1] for p in pts])
        h = np.nan_to_num(np.array([p[2] for p in pts]), nan=0.0)
        top = np.minimum(m + h, hi) if hi is not None else m + h
        bot = np.maximum(m - h, lo) if lo is not None else m - h
        ax.errorbar(x, m, yerr=[m - bot, top - m], capsize=3, lw=1.3, ms=5, **style)

    for ax, (name, ylabel, lo, hi) in zip(axes, _SUMMARY):
        series(ax, a.proposed, [g.w_s for g in a.proposed], name, lo, hi,
               color=_ROLE_COLOUR["proposed"], marker="o", label="proposed (w_S)")
        if a.controls:
            series(ax, a.controls, [g.w_s + offset for g in a.controls], name, lo, hi,
                   color=_ROLE_COLOUR["control"], marker="s", ls="--",
                   label="fall-penalty control of w_S")
        if a.baseline is not None:
            series(ax, [a.baseline], [x_base], name, lo, hi, color=_ROLE_COLOUR["baseline"],
                   marker="^", ls="none", label="conventional baseline")
        ticks = sorted({round(g.w_s, 6) for g in a.proposed})
        step = max(1, math.ceil(len(ticks) / 6))
        shown = ticks[::step] + ([ticks[-1]] if ticks and ticks[-1] not in ticks[::step] else [])
        ax.set_xticks(shown + ([x_base] if a.baseline is not None else []),
                      [f"{t:g}" for t in shown] + (["baseline"] if a.baseline is not None else []))
        ax.set_xlabel("w_S (similarity weight, dimensionless)", fontsize=9)
        ax.set_ylabel(ylabel if name != "similarity"
                      else f"final S_m ({_kind_label(a.similarity_kind)}; dimensionless)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
        if name == "falls_per_trial":
            ax.set_ylim(bottom=0.0)
        ax.set_xlim(min(ws) - 0.06 * span, (x_base if a.baseline is not None else max(ws)) + 0.06 * span)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8, loc="best")
    fig.suptitle(f"End of learning: the final via-points' trial (learning update {a.num_updates}) "
                 "and the falls during learning; mean over runs, 95 % t-interval (clipped to the "
                 "valid range)", fontsize=10)
    return fig


def learning_figure(a: Analysis):
    """The learning signal per update and group, as heatmaps (rows: groups, columns: updates)."""
    from matplotlib import colormaps
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    kind = a.similarity_kind
    P = max(a.num_parameters, 1)
    quantities = (
        ("parameters moved by the step\n(fraction of P)",
         lambda: (a.rows("moved_up") + a.rows("moved_down")) / P, None, None, "viridis"),
        ("SE of A+ - A-\n(E_L units, mean over parameters)", lambda: a.rows("diff_se"), None, None, "magma"),
        ("fall fraction of the\nperturbed trials", lambda: a.rows("trials_fall_fraction"), 0.0, None, "Reds"),
        (f"S of the non-fallen perturbed trials\n({_kind_label(kind)}, used; dimensionless)",
         lambda: a.rows(f"trials_{kind}_upright"), None, None, "cividis"),
    )
    groups = a.groups
    fig = Figure(figsize=(12, 1.5 + 0.28 * len(groups) * 2 + 1.2), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, sharey=True)
    for ax, (title, get, vmin, vmax, cmap_name) in zip(axes.flat, quantities):
        values = get()
        k = values.shape[1]
        img = np.full((len(groups), max(k, 1)), np.nan)
        for i, g in enumerate(groups):
            if k:
                img[i] = _nanmean(values[np.asarray(g.rows, int)], axis=0)
        cmap = colormaps[cmap_name].with_extremes(bad="lightgrey")
        finite = img[np.isfinite(img)]
        lo = vmin if vmin is not None else (float(finite.min()) if finite.size else 0.0)
        hi = vmax if vmax is not None else (float(finite.max()) if finite.size else 1.0)
        if hi <= lo:  # a constant: any small range shows it
            hi = lo + max(0.01, 0.01 * abs(lo))
        im = ax.imshow(np.ma.masked_invalid(img), aspect="auto", interpolation="nearest", cmap=cmap,
                       vmin=lo, vmax=hi, extent=(-0.5, max(k, 1) - 0.5, len(groups) - 0.5, -0.5))
        cb = fig.colorbar(im, ax=ax, shrink=0.9)
        cb.ax.tick_params(labelsize=7)
        ax.set_title(title, fontsize=9)
        ax.set_yticks(range(len(groups)), [g.label for g in groups], fontsize=7)
        ax.tick_params(axis="x", labelsize=8)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in axes[1]:
        ax.set_xlabel("learning update u (its perturbed trials and step)", fontsize=9)
    fig.suptitle("Learning you can see: what each update's step did (mean over the runs of a "
                 "group; grey: no value)", fontsize=10)
    return fig


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    return path


def draw_figures(a: Analysis, out_dir) -> dict[str, Path]:
    """Write every PNG of the report into out_dir; returns {figure key: path}."""
    out = Path(out_dir)
    paths = {c.key: _save(curve_figure(a, c), out / c.figure) for c in CURVES}
    paths["summary"] = _save(summary_figure(a), out / SUMMARY_FIGURE)
    paths["learning"] = _save(learning_figure(a), out / LEARNING_FIGURE)
    return paths
