"""The learning report of a training run: report.md with verdicts on the paper's Sec. 5.2 claims.

``write_report(run_dir)`` reads the run only through :mod:`mjx_imitation.rundir`
(:func:`~mjx_imitation.rundir.read_metrics`, and :func:`~mjx_imitation.rundir.restore` for the
robustness of the learned walks) and writes into the run directory

- ``fig11_distance.png``, ``fig12_falls.png``, ``fig13_em.png``, ``fig14_similarity.png``: the
  paper's Figs. 11-14 as small multiples, one panel per w_S (its fall-penalty control drawn in
  the same panel) and one for the conventional baseline;
- ``fig_summary.png``: the end-of-learning distance, falls per trial and S_m against w_S, 95 %
  t-intervals over runs, the baseline beside and the controls as a second series;
- ``fig_learning.png``: the learning signal per update (parameters moved by the step, standard
  error of A+ - A-, fall fraction of the perturbed trials, S of the non-fallen ones);
- ``report.md``: for each claim of the paper's Sec. 5.2 the verdict of *this* run, the numbers and
  the mechanism; the learning signal; the fall-penalty controls; the baseline's fit; the
  robustness of each group's best learned walk; the demonstration, config and timing.

Update numbering (:mod:`mjx_imitation.rundir`): learning update u = 0 .. U names the via-points
after u updates. ``per_run[f][r][u]`` (u < U) is the trial of update u's via-points and
``final.per_run[f][r]`` the trial of update U's, the learned result that is checkpointed and
exported. Curves run over u = 0 .. U with the final trial at u = U. Every "end of learning"
number is the final trial's, never the last ``per_run`` entry. Falls are those of the M perturbed
trials of each update, given per trial (falls / trials).

Group values are mean ± sample standard deviation over the runs; curve bands are ±1 standard
deviation over runs, clipped to the quantity's valid range (S <= 1, falls per trial in [0, 1]);
the summary figure's intervals are 95 % Student-t intervals. The statistics are scipy.stats
(Spearman's rho, Welch's t-test, t quantiles), in :mod:`mjx_imitation.report_stats`; the figures
are drawn by :mod:`mjx_imitation.report_figures`, which imports matplotlib inside the drawing
functions (Agg canvas, no pyplot state). This module re-exports their public names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np

from mjx_imitation import report_declared
from mjx_imitation import rundir
from mjx_imitation.report_figures import (curve_figure, draw_figures, learning_figure,
                                          summary_figure)
from mjx_imitation.report_stats import (_finite, _mean_std, _nanmean, _spearman_lower, band,
                                        t_interval, welch)

__all__ = ["Curve", "CURVES", "FIGURES", "Claim", "Group", "Analysis", "curve", "band",
           "t_interval", "welch", "best_of", "best_runs", "analyse", "robustness_of",
           "curve_figure", "summary_figure", "learning_figure", "draw_figures", "render_markdown",
           "write_report"]


class Curve(NamedTuple):
    """One learning curve of the paper's Figs. 11-14.

    key: the quantity (:func:`curve`); figure: its PNG; lower/upper: the valid range its band is
    clipped to (None: unbounded).
    """

    key: str
    figure: str
    title: str
    ylabel: str
    lower: float | None
    upper: float | None


CURVES = (
    Curve("distance", "fig11_distance.png", "Walking distance D of the current via-points "
          "(cf. paper Fig. 11)", "D (m)", None, None),
    Curve("falls_per_trial", "fig12_falls.png", "Falls of the perturbed trials, per trial, over the "
          "updates so far (cf. paper Fig. 12)", "falls per perturbed trial", 0.0, 1.0),
    Curve("e_m", "fig13_em.png", "E_M = D - P_M of the current via-points (cf. paper Fig. 13)",
          "E_M (m)", None, None),
    Curve("similarity", "fig14_similarity.png", "Similarity S_m of the current via-points "
          "(cf. paper Fig. 14)", "S_m (dimensionless)", None, 1.0),
)
SUMMARY_FIGURE = "fig_summary.png"
LEARNING_FIGURE = "fig_learning.png"
FIGURES = {c.key: c.figure for c in CURVES} | {"summary": SUMMARY_FIGURE, "learning": LEARNING_FIGURE}
REPORT_FILE = "report.md"

SPEARMAN_SUPPORT = -0.7      # claim 2 is supported at a rank correlation this negative or more
FAR_MORE_RATIO = 2.0         # claim 3: "far more often" = at least twice the falls per trial
ALPHA = 0.05                 # "differ": Welch's two-sided p below this
CLIMB_WINDOW = 10            # "learning climbs": the last 10 updates against update 0
_TOL = 1e-6                  # w_S are stored as float32

SUPPORTED, NOT_SUPPORTED = "supported", "not supported"


def _inconclusive(why: str) -> str:
    return f"inconclusive ({why})"


# ---------------------------------------------------------------------------------------------
# a metrics.json document as arrays


def _rows(doc: dict, name: str, fit: bool = False) -> np.ndarray:
    """per_run[name] (or baseline_fit.per_run[name]) as a float array [runs, updates], null -> NaN."""
    rows = (doc.get("baseline_fit") or {}).get("per_run", {}).get(name, []) if fit else doc["per_run"][name]
    n = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), n), np.nan)
    for i, row in enumerate(rows):
        out[i, : len(row)] = [np.nan if v is None else float(v) for v in row]
    return out


def _final(doc: dict, name: str) -> np.ndarray:
    """final.per_run[name] as [R] floats (NaN everywhere while the run has no final trial)."""
    R = len(doc["runs"])
    if doc.get("final") is None:
        return np.full(R, np.nan)
    return np.array([np.nan if v is None else float(v) for v in doc["final"]["per_run"][name]])


def _num_policies(doc: dict) -> int:
    return int(doc["config"]["learning"]["num_policies"])


def curve(doc: dict, key: str) -> tuple[np.ndarray, np.ndarray]:
    """One learning curve of every run: (x [n], learning updates u; values [R, n]).

    ``distance``, ``e_m``, ``similarity`` (and any other trial field): the trial of update u's
    via-points for u < completed_updates, then the final trial at u = U once the run has one.
    ``falls_per_trial``: the perturbed trials of updates 0 .. u that fell, per trial
    (cumulative_falls / ((u + 1) M)), at u = 0 .. completed_updates - 1.
    """
    if key == "falls_per_trial":
        cum = _rows(doc, "cumulative_falls")
        x = np.arange(cum.shape[1])
        return x, cum / ((x + 1) * _num_policies(doc))
    if key not in rundir.trial_fields():
        raise KeyError(f"no learning curve {key!r}")
    values = _rows(doc, key)
    x = np.arange(values.shape[1])
    if doc.get("final") is not None:
        values = np.concatenate([values, _final(doc, key)[:, None]], axis=1)
        x = np.append(x, int(doc["final"]["update"]))
    return x, values


def best_of(e_m, candidates: list[int]) -> int:
    """The run of ``candidates`` (indices into ``e_m``, at least one) with the highest E_M: NaN
    (and any other non-finite value) counts as worst, ties go to the first candidate. The rule of
    :func:`best_runs` and of ``export``'s default run."""
    values = np.asarray(e_m, np.float64)[candidates]
    values = np.where(np.isfinite(values), values, -np.inf)
    return candidates[int(np.argmax(values))]


def best_runs(doc: dict) -> dict[str, int]:
    """The best run of each group: the highest final E_M, as ``export`` chooses (:func:`best_of`:
    NaN counts as worst, ties go to the first run). While the run has no final trial: the highest
    E_M of the last measured update (the group's first run before any update)."""
    if doc.get("final") is not None:
        e_m = _final(doc, "e_m")
    else:
        rows = _rows(doc, "e_m")
        e_m = rows[:, -1] if rows.shape[1] else np.zeros(len(doc["runs"]))
    out = {}
    for g in doc["groups"]:
        idx = [i for i, r in enumerate(doc["runs"]) if r["group"] == g]
        if idx:
            out[g] = best_of(e_m, idx)
    return out


# ---------------------------------------------------------------------------------------------
# analysis


@dataclass
class Group:
    """The runs of one group: a w_S of the proposed method, its fall-penalty control, or the
    conventional baseline.

    w_s: the similarity weight of E_L; for a control, the w_S it stands in for.
    kind: "proposed", "control" or "baseline".
    final / start: trial field -> [runs] of the final via-points (NaN without a final trial) and of
      learning update 0's via-points (NaN before any update).
    falls: [runs] perturbed trials fallen during learning; trials: perturbed trials per run so far.
    """

    label: str
    w_s: float
    kind: str
    rows: list[int]
    final: dict = field(default_factory=dict)
    start: dict = field(default_factory=dict)
    falls: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trials: int = 0

    @property
    def baseline(self) -> bool:
        return self.kind == "baseline"

    @property
    def control(self) -> bool:
        return self.kind == "control"

    def values(self, name: str) -> np.ndarray:
        """[runs]: a final trial field, ``start_<field>``, ``falls`` or ``falls_per_trial``."""
        if name == "falls":
            return self.falls
        if name == "falls_per_trial":
            return self.falls / self.trials if self.trials else np.full(len(self.rows), np.nan)
        if name.startswith("start_"):
            return self.start[name[len("start_"):]]
        return self.final[name]

    def stat(self, name: str) -> tuple[float, float, int]:
        return _mean_std(self.values(name))

    def mean(self, name: str) -> float:
        return self.stat(name)[0]


@dataclass
class Claim:
    """One statement of the paper's section 5.2 and what this run says about it."""

    number: int
    statement: str
    verdict: str            # "supported", "not supported" or "inconclusive (why)"
    evidence: list[str]     # lines of markdown with the numbers and the mechanism


@dataclass
class Analysis:
    """What report.md says: the groups, the verdicts, notes on missing data, and (filled by
    :func:`robustness_of`) the robustness of each group's best walk."""

    path: Path
    doc: dict
    completed: int          # learning updates completed
    num_updates: int        # U
    groups: list[Group]
    claims: list[Claim] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    robustness: dict | None = None
    reachable: dict | None = None

    @property
    def finished(self) -> bool:
        """Whether the final via-points have their trial (``final`` in metrics.json)."""
        return self.doc.get("final") is not None

    @property
    def num_policies(self) -> int:
        return _num_policies(self.doc)

    @property
    def num_parameters(self) -> int:
        return len(self.doc.get("parameters") or [])

    @property
    def evaluation(self) -> dict:
        return self.doc["config"].get("evaluation") or {}

    @property
    def similarity_kind(self) -> str:
        return str(self.evaluation.get("similarity", "posture"))

    @property
    def proposed(self) -> list[Group]:
        return [g for g in self.groups if g.kind == "proposed"]

    @property
    def controls(self) -> list[Group]:
        return [g for g in self.groups if g.kind == "control"]

    @property
    def baseline(self) -> Group | None:
        return next((g for g in self.groups if g.baseline), None)

    def group(self, label: str) -> Group | None:
        return next((g for g in self.groups if g.label == label), None)

    def weight(self, w_s: float, kind: str = "proposed") -> Group | None:
        return next((g for g in self.groups if g.kind == kind and abs(g.w_s - w_s) < _TOL), None)

    def curve(self, key: str):
        return curve(self.doc, key)

    def rows(self, name: str) -> np.ndarray:
        return _rows(self.doc, name)


def _load(source) -> tuple[dict, Path]:
    if isinstance(source, dict):
        return rundir.validate_metrics(source), Path(rundir.METRICS_FILE)
    path = Path(source)
    if path.is_dir() or not path.name.endswith(".json"):
        path = path / rundir.METRICS_FILE
    return rundir.read_metrics(path), path


def _groups_of(doc: dict) -> list[Group]:
    rows: dict[str, list[int]] = {}
    first: dict[str, dict] = {}
    for i, r in enumerate(doc["runs"]):
        rows.setdefault(str(r["group"]), []).append(i)
        first.setdefault(str(r["group"]), r)
    order = [g for g in doc["groups"] if g in rows] + [g for g in rows if g not in doc["groups"]]
    out = []
    for lab in order:
        r = first[lab]
        kind = "baseline" if r.get("baseline") else "control" if r.get("control") else "proposed"
        w = r.get("control_w_s") if kind == "control" else r.get("w_s")
        out.append(Group(lab, math.nan if w is None else float(w), kind, rows[lab]))
    return out


def analyse(source) -> Analysis:
    """Group statistics and the verdicts on the paper's claims (no drawing, no simulation).

    Args:
      source: a run directory, a metrics.json path, or a metrics.json document (dict).
    Raises:
      rundir.RunDirError: metrics.json is missing or malformed (the message names the file).
    """
    doc, path = _load(source)
    done, total = int(doc["completed_updates"]), int(doc["num_updates"])
    notes: list[str] = []
    if doc.get("final") is None:
        notes.append(f"**Partial run:** {done} of {total} learning updates completed and no trial "
                     "of the final via-points yet: the end-of-learning numbers are n/a and the "
                     "claims about them inconclusive; falls are over the updates completed so far.")
    fit = doc.get("baseline_fit") or {}
    if fit and fit.get("completed_updates", 0) < fit.get("num_updates", 0):
        notes.append(f"**Baseline fit incomplete:** {fit.get('completed_updates')} of "
                     f"{fit.get('num_updates')} fit updates completed.")
    M = _num_policies(doc)
    groups = _groups_of(doc)
    cum = _rows(doc, "cumulative_falls")
    trial_rows = {f: _rows(doc, f) for f in rundir.trial_fields()}
    for g in groups:
        idx = np.asarray(g.rows, int)
        g.final = {f: _final(doc, f)[idx] for f in rundir.trial_fields()}
        g.start = {f: (trial_rows[f][idx, 0] if done else np.full(len(idx), np.nan))
                   for f in rundir.trial_fields()}
        g.falls = cum[idx, done - 1] if done else np.full(len(idx), np.nan)
        g.trials = done * M
    for f in ("distance", "similarity", "e_m"):
        n_nan = int(np.sum(~np.isfinite(trial_rows[f])))
        if doc.get("final") is not None:
            n_nan += int(np.sum(~np.isfinite(_final(doc, f))))
        if n_nan:
            notes.append(f"`{f}` has {n_nan} missing or non-finite value(s) (null in "
                         "metrics.json); they are left out of the means.")
    if not any(g.baseline for g in groups):
        notes.append("No conventional baseline in this run (`sweep.baseline: false`).")
    a = Analysis(path, doc, done, total, groups, notes=notes)
    a.claims = [_claim_distance(a), _claim_falls_trend(a), _claim_baseline_falls(a),
                _claim_similarity(a), _claim_baseline_distance(a), _claim_full_imitation(a)]
    return a


# ---------------------------------------------------------------------------------------------
# text helpers


def _ws_label(g: Group) -> str:
    if g.baseline:
        return "baseline"
    return f"control of w_S = {g.w_s:g}" if g.control else f"w_S = {g.w_s:g}"


def _f(x, digits: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _p(p: float) -> str:
    return "n/a" if not math.isfinite(p) else f"{p:.2g}"


def _pm(stat: tuple[float, float, int], digits: int = 3) -> str:
    m, s, n = stat
    if n == 0:
        return "n/a"
    if n == 1 or not math.isfinite(s):
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def _final_text(a: Analysis) -> str:
    return f"the final via-points' trial (learning update {a.num_updates})"


def _not_finished(a: Analysis) -> str:
    return f"learning not finished: {a.completed} of {a.num_updates} updates, no final trial yet"


def _kind_label(kind: str) -> str:
    return {"posture": "posture, Eq. 2", "motion": "motion, centred postures"}.get(kind, kind)


def _gains(a: Analysis, groups, name: str) -> list[str]:
    return [f"{_ws_label(g)} {np.nanmean(g.values(name) - g.values('start_' + name)):+.3f}"
            if np.any(np.isfinite(g.values(name) - g.values("start_" + name))) else f"{_ws_label(g)} n/a"
            for g in groups]


def _fallen_text(g: Group) -> str:
    fell = _finite(g.values("fell"))
    return f"{int(np.sum(fell > 0))}/{fell.size}" if fell.size else "n/a"


def _moved_fraction(a: Analysis, g: Group) -> float:
    """Mean over updates and runs of the fraction of the parameters the step moved."""
    P = a.num_parameters
    if not P or not a.completed:
        return math.nan
    idx = np.asarray(g.rows, int)
    moved = a.rows("moved_up")[idx] + a.rows("moved_down")[idx]
    return float(_nanmean(moved) / P)


def _fallen_similarity_loss(a: Analysis, g: Group) -> float:
    """How much S_m (the configured kind) a fallen perturbed trial loses against a non-fallen one,
    from the per-update means: S_all = (1 - f) S_upright + f S_fallen, f the fall fraction.
    Averaged over updates and runs weighted by the falls; NaN if no update had 0 < f < 1."""
    idx = np.asarray(g.rows, int)
    f = a.rows("trials_fall_fraction")[idx]
    s_all = a.rows("trials_similarity")[idx]
    s_up = a.rows(f"trials_{a.similarity_kind}_upright")[idx]
    ok = np.isfinite(f) & np.isfinite(s_all) & np.isfinite(s_up) & (f > 0) & (f < 1)
    if not np.any(ok):
        return math.nan
    s_fallen = (s_all[ok] - (1 - f[ok]) * s_up[ok]) / f[ok]
    return float(np.sum(f[ok] * (s_up[ok] - s_fallen)) / np.sum(f[ok]))


def _effective_penalty(a: Analysis, g: Group) -> tuple[float, float]:
    """(the fall's price in E_L divided by the distance weight w_D, in units of
    D / distance_scale: (P_L + w_S dS_fall) / (1 - w_S); dS_fall) for a proposed group."""
    P_L = float(a.evaluation.get("fall_penalty", 1.0))
    ds = _fallen_similarity_loss(a, g)
    if g.w_s >= 1 - _TOL:
        return math.inf, ds
    return (P_L + g.w_s * (ds if math.isfinite(ds) else 0.0)) / (1 - g.w_s), ds


# ---------------------------------------------------------------------------------------------
# the claims of Sec. 5.2


def _claim_distance(a: Analysis) -> Claim:
    st = "Learning with 0 < w_S < 1 walks farther than with w_S = 0 or w_S = 1 (Fig. 11)."
    prop = [g for g in a.proposed if math.isfinite(g.mean("distance"))]
    ev = [f"Distance D of {_final_text(a)}, mean ± std over runs:"]
    ev += [f"- {_ws_label(g)}: {_pm(g.stat('distance'))} m" for g in prop]
    if not a.finished:
        return Claim(1, st, _inconclusive(_not_finished(a)), ev)
    lo, hi = a.weight(0.0), a.weight(1.0)
    lo = lo if lo in prop else None
    hi = hi if hi in prop else None
    inner = [g for g in prop if _TOL < g.w_s < 1 - _TOL]
    missing = [name for name, g in (("w_S = 0", lo), ("w_S = 1", hi)) if g is None]
    if missing or not inner:
        why = ("no " + " and no ".join(missing) + " group") if missing else "no 0 < w_S < 1 group"
        return Claim(1, st, _inconclusive(why + " with finite distances"), ev)
    d_lo, d_hi = lo.mean("distance"), hi.mean("distance")
    d_in = np.array([g.mean("distance") for g in inner])
    best = inner[int(np.argmax(d_in))]
    d_best, d_mean = float(d_in.max()), float(d_in.mean())
    beat = [g for g, d in zip(inner, d_in) if d > max(d_lo, d_hi)]
    end = lo if d_lo >= d_hi else hi
    ev += [f"Interior weights: mean {_f(d_mean)} m, best {_f(d_best)} m ({_ws_label(best)}); "
           f"endpoints: w_S = 0 {_f(d_lo)} m, w_S = 1 {_f(d_hi)} m. "
           f"{len(beat)} of {len(inner)} interior weights walk farther than both endpoints; "
           f"best interior vs the better endpoint ({_ws_label(end)}): Welch p = "
           f"{_p(welch(best.values('distance'), end.values('distance')))}."]
    spread = [s for g in (lo, hi, *inner) if math.isfinite(s := g.stat("distance")[1])]
    margin = d_mean - max(d_lo, d_hi)
    if spread and 0 < margin < float(np.mean(spread)):
        ev.append(f"Caution: the margin ({_f(margin)} m) is smaller than the typical run-to-run "
                  f"standard deviation ({_f(float(np.mean(spread)))} m).")
    ev.append("Mechanism: D enters E_L with the weight w_D = 1 - w_S (not at all at w_S = 1), and "
              "a trial's distance stops at its fall. Distance gained over learning (final - "
              "update 0) and the final trials that fell:")
    ev += [f"- {gain} m, {_fallen_text(g)} fell" for g, gain in zip(prop, _gains(a, prop, "distance"))]
    if d_mean > d_lo and d_mean > d_hi:
        verdict = SUPPORTED
    elif d_best <= max(d_lo, d_hi):
        verdict = NOT_SUPPORTED
    else:
        verdict = _inconclusive(f"only the best interior weight ({_ws_label(best)}) beats both "
                                "endpoints; the interior weights on average do not")
    return Claim(1, st, verdict, ev)


def _claim_falls_trend(a: Analysis) -> Claim:
    st = "Falls during learning decrease as w_S grows (Fig. 12(b))."
    prop = [g for g in a.proposed if math.isfinite(g.mean("falls_per_trial"))]
    ev = [f"Falls per perturbed trial over the {a.completed} learning updates "
          f"({a.completed * a.num_policies} trials per run), mean ± std over runs:"]
    ev += [f"- {_ws_label(g)}: {_pm(g.stat('falls_per_trial'), 4)}" for g in prop]
    if a.completed < 1:
        return Claim(2, st, _inconclusive("no learning update completed"), ev)
    if len(prop) < 3:
        return Claim(2, st, _inconclusive(f"only {len(prop)} w_S group(s) with finite falls; a "
                                          "trend needs at least 3"), ev)
    w = np.array([g.w_s for g in prop])
    rates = np.array([g.mean("falls_per_trial") for g in prop])
    rho, p = _spearman_lower(w, rates)
    if not math.isfinite(rho):
        why = "no learning run fell" if np.all(rates == 0) else "equal falls for every w_S"
        return Claim(2, st, _inconclusive(why + ": the rank correlation is undefined"), ev)
    run_w = np.concatenate([np.full(len(g.rows), g.w_s) for g in prop])
    run_f = np.concatenate([g.values("falls_per_trial") for g in prop])
    fin = np.isfinite(run_f)
    rho_runs, _ = _spearman_lower(run_w[fin], run_f[fin])
    ev.append(f"Spearman rank correlation between w_S and the mean falls per trial: "
              f"rho = {rho:+.3f} over {len(prop)} weights (one-sided p = {_p(p)}); over the "
              f"{int(fin.sum())} single runs: rho = {_f(rho_runs)}.")
    ev += _falls_mechanism(a, prop)
    if rho <= SPEARMAN_SUPPORT:
        verdict = SUPPORTED
    elif rho >= 0:
        verdict = NOT_SUPPORTED
    else:
        verdict = _inconclusive(f"the rank correlation is negative but weak: rho = {rho:+.3f}, "
                                f"above {SPEARMAN_SUPPORT}")
    return Claim(2, st, verdict, ev)


def _falls_mechanism(a: Analysis, prop: list[Group]) -> list[str]:
    frames = a.evaluation.get("similarity_frames", "all")
    lines = ["Mechanism: the price of a fall in E_L relative to the distance term, "
             "(P_L + w_S dS) / (1 - w_S) in units of D / distance_scale, dS being the S_m a fallen "
             "perturbed trial lost against a standing one in this run (S_m over "
             + ("all frames, so a fall also lowers S_m" if frames == "all" else "the frames before the fall")
             + "):"]
    for g in prop:
        pen, ds = _effective_penalty(a, g)
        price = "inf (only S_m and P_L rank the trials)" if math.isinf(pen) else _f(pen, 2)
        lines.append(f"- {_ws_label(g)}: {price}"
                     + (f", dS = {_f(ds, 3)}" if math.isfinite(ds) and g.w_s > _TOL else ""))
    pairs = [(g, a.weight(g.w_s, "control")) for g in prop]
    pairs = [(g, c) for g, c in pairs if c is not None]
    if not pairs:
        return lines + ["No fall-penalty controls in this run (`sweep.controls`) to tell the bias "
                        "from the penalty."]
    lines.append("Against the fall-penalty controls (the same weights, S_m replaced by what it "
                 "carries of falls), falls per trial:")
    lines += [f"- {_ws_label(g)}: {_f(g.mean('falls_per_trial'), 4)} vs control "
              f"{_f(c.mean('falls_per_trial'), 4)} (Welch p = "
              f"{_p(welch(g.values('falls_per_trial'), c.values('falls_per_trial')))})" for g, c in pairs]
    return lines


def _claim_baseline_falls(a: Analysis) -> Claim:
    st = ("The conventional baseline (fitted to the demonstration, then learned with w_S = 0) "
          "falls far more often during learning than the proposed method (Fig. 12(a)).")
    prop = [g for g in a.proposed if math.isfinite(g.mean("falls_per_trial"))]
    base = a.baseline
    ev: list[str] = []
    if base is None or not math.isfinite(base.mean("falls_per_trial")):
        return Claim(3, st, _inconclusive("no baseline group in this run" if base is None
                                          else "the baseline has no finite falls"), ev)
    if not prop:
        return Claim(3, st, _inconclusive("no proposed-method group with finite falls"), ev)
    fb = base.mean("falls_per_trial")
    fp = float(np.mean([g.mean("falls_per_trial") for g in prop]))
    ratio = fb / fp if fp > 0 else (math.inf if fb > 0 else math.nan)
    ev.append(f"Falls per perturbed trial during learning: baseline {_f(fb, 4)} (mean over "
              f"{base.stat('falls')[2]} runs, {_f(base.mean('falls'), 1)} of "
              f"{base.trials} trials), proposed method {_f(fp, 4)} (mean over the {len(prop)} "
              f"w_S groups); ratio baseline / proposed = "
              f"{_f(ratio, 2) if math.isfinite(ratio) else ratio}.")
    zero = a.weight(0.0)
    if zero is not None and zero.mean("falls_per_trial") > 0:
        ev.append(f"Against w_S = 0 alone (the same objective from the stock via-points): "
                  f"{_f(zero.mean('falls_per_trial'), 4)} falls per trial, ratio "
                  f"{_f(fb / zero.mean('falls_per_trial'), 2)} (Welch p = "
                  f"{_p(welch(base.values('falls_per_trial'), zero.values('falls_per_trial')))}).")
    f0 = a.rows("trials_fall_fraction")
    start_b = _nanmean(f0[np.asarray(base.rows), 0]) if a.completed else math.nan
    start_z = _nanmean(f0[np.asarray(zero.rows), 0]) if a.completed and zero is not None else math.nan
    ev.append("Mechanism: the baseline learns with w_S = 0 (E_L = D / distance_scale - P_L, the "
              "lowest price of a fall among the weights) from its fitted via-points; the fall "
              f"fraction of the perturbed trials at learning update 0 is {_f(start_b)} for the "
              f"baseline and {_f(start_z)} for w_S = 0 (the stock via-points), so the fit "
              + ("moved the start closer to a fall." if start_b > start_z else
                 "did not move the start closer to a fall." if math.isfinite(start_b - start_z)
                 else "cannot be compared with the stock start.") + " (Section 'Baseline fit'.)")
    if a.completed < 1:
        return Claim(3, st, _inconclusive("no learning update completed"), ev)
    if math.isnan(ratio):
        return Claim(3, st, _inconclusive("no run fell during learning"), ev)
    if ratio >= FAR_MORE_RATIO:
        verdict = SUPPORTED
    elif ratio <= 1:
        verdict = NOT_SUPPORTED
    else:
        verdict = _inconclusive(f"the baseline falls more often, but only {ratio:.2f} times as "
                                f"often (\"far more\" taken as >= {FAR_MORE_RATIO:g} times)")
    return Claim(3, st, verdict, ev)


def _claim_similarity(a: Analysis) -> Claim:
    st = "The similarity S decreases during learning for every curve except w_S = 1 (Fig. 14)."
    groups = [g for g in a.proposed + ([a.baseline] if a.baseline else [])
              if math.isfinite(g.mean("start_similarity")) and math.isfinite(g.mean("similarity"))]
    ev = [f"S_m ({_kind_label(a.similarity_kind)}) of the current via-points at learning update 0 "
          f"vs {_final_text(a)}, mean over runs:"]
    for g in groups:
        s0, s1 = g.mean("start_similarity"), g.mean("similarity")
        ev.append(f"- {_ws_label(g)}: {_f(s0, 4)} -> {_f(s1, 4)} (change {s1 - s0:+.4f})")
    if not a.finished:
        return Claim(4, st, _inconclusive(_not_finished(a)), ev)
    kind = a.similarity_kind
    up = a.rows(f"trials_{kind}_upright")
    ev.append("Mechanism: S_m is in E_L with the weight w_S only, and a parameter moves wherever "
              "A+ or A- wins, even when the difference is within its noise. Fraction of the "
              "parameters the step moved per update, and S of the non-fallen perturbed trials at "
              f"the first and last update (0 -> {a.completed - 1}):")
    for g in groups:
        idx = np.asarray(g.rows, int)
        first, last = _nanmean(up[idx, 0]), _nanmean(up[idx, -1])
        ev.append(f"- {_ws_label(g)}: moved {_f(_moved_fraction(a, g), 2)}; S {_f(first, 4)} -> "
                  f"{_f(last, 4)}")
    one = next((g for g in groups if not g.baseline and abs(g.w_s - 1) < _TOL), None)
    others = [g for g in groups if g is not one]
    if not others:
        return Claim(4, st, _inconclusive("no group other than w_S = 1"), ev)
    dec = [g for g in others if g.mean("similarity") < g.mean("start_similarity")]
    not_dec = [g for g in others if g not in dec]
    exceptions = f" (not for: {', '.join(_ws_label(g) for g in not_dec)})" if not_dec else ""
    ev.append(f"S decreased for {len(dec)} of the {len(others)} curves other than w_S = 1"
              f"{exceptions}.")
    if one is None:
        return Claim(4, st, _inconclusive("no w_S = 1 group to test the exception"), ev)
    one_dec = one.mean("similarity") < one.mean("start_similarity")
    ev.append(f"w_S = 1: S {'decreased' if one_dec else 'did not decrease'}.")
    if one_dec or len(dec) * 2 <= len(others):
        verdict = NOT_SUPPORTED
    elif not not_dec:
        verdict = SUPPORTED
    else:
        verdict = _inconclusive(f"S decreased for most but not all curves other than w_S = 1: "
                                f"{len(not_dec)} did not")
    return Claim(4, st, verdict, ev)


def _claim_baseline_distance(a: Analysis) -> Claim:
    st = "The conventional baseline walks farther than the proposed method (Fig. 11)."
    base = a.baseline
    prop = [g for g in a.proposed if math.isfinite(g.mean("distance"))]
    if not a.finished:
        return Claim(5, st, _inconclusive(_not_finished(a)), [])
    if base is None or not math.isfinite(base.mean("distance")):
        return Claim(5, st, _inconclusive("no baseline group with finite distances"), [])
    if not prop:
        return Claim(5, st, _inconclusive("no proposed-method group with finite distances"), [])
    best = max(prop, key=lambda g: g.mean("distance"))
    db, dp = base.mean("distance"), best.mean("distance")
    ev = [f"Distance of {_final_text(a)}: baseline {_pm(base.stat('distance'))} m; best proposed "
          f"{_pm(best.stat('distance'))} m ({_ws_label(best)}); Welch p = "
          f"{_p(welch(base.values('distance'), best.values('distance')))}."]
    zero = a.weight(0.0)
    stock = (f"; the stock via-points (w_S = 0 at update 0): D {_f(zero.mean('start_distance'))} m, "
             f"S_m {_f(zero.mean('start_similarity'), 4)}") if zero is not None else ""
    ev.append(f"Mechanism: the baseline optimises the same E_L as w_S = 0, from the via-points its "
              f"fit to the demonstration left: at learning update 0 D "
              f"{_f(base.mean('start_distance'))} m, S_m {_f(base.mean('start_similarity'), 4)}"
              f"{stock}. Distance gained over learning: " + ", ".join(
                  _gains(a, [base] + ([zero] if zero is not None else []), "distance")) + " m.")
    return Claim(5, st, SUPPORTED if db > dp else NOT_SUPPORTED, ev)


def _claim_full_imitation(a: Analysis) -> Claim:
    st = ("w_S = 1 walks shorter than the other weights, yet farther than at the beginning of "
          "learning (Fig. 11).")
    prop = [g for g in a.proposed if math.isfinite(g.mean("distance"))]
    one = next((g for g in prop if abs(g.w_s - 1) < _TOL), None)
    if not a.finished:
        return Claim(6, st, _inconclusive(_not_finished(a)), [])
    if one is None:
        return Claim(6, st, _inconclusive("no w_S = 1 group with finite distances"), [])
    rest = [g for g in prop if g is not one]
    d1, d0 = one.mean("distance"), one.mean("start_distance")
    ev = [f"w_S = 1: {_f(d0)} m at learning update 0, {_f(d1)} m in {_final_text(a)} "
          f"(Welch p = {_p(welch(one.values('distance'), one.values('start_distance')))})."]
    ev.append(f"Mechanism: at w_S = 1 the distance weight w_D is 0, so D is not in E_L; it "
              f"changes only as a side effect of S_m and of the fall penalty (falls per perturbed "
              f"trial {_f(one.mean('falls_per_trial'), 4)}, S_m {_f(one.mean('start_similarity'), 4)}"
              f" -> {_f(one.mean('similarity'), 4)}).")
    if not rest:
        return Claim(6, st, _inconclusive("no other w_S group to compare with"), ev)
    d_min_other = min(g.mean("distance") for g in rest)
    ev.insert(1, f"Shortest final distance among the other weights: {_f(d_min_other)} m.")
    shorter, gained = d1 < d_min_other, d1 > d0
    if shorter and gained:
        verdict = SUPPORTED
    elif not shorter and not gained:
        verdict = NOT_SUPPORTED
    else:
        verdict = _inconclusive(("shorter than the others" if shorter else "not the shortest")
                                + (", and farther than at the start" if gained
                                   else ", but not farther than at the start"))
    return Claim(6, st, verdict, ev)


# ---------------------------------------------------------------------------------------------
# report sections beyond the claims


def _md_table(head: list[str], rows: list[list[str]]) -> list[str]:
    return (["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            + ["| " + " | ".join(r) + " |" for r in rows])


def _end_table(a: Analysis) -> list[str]:
    kind = a.similarity_kind
    head = ["group", "runs", "D (m)", "final trials fell", "falls per trial (learning)", "E_M (m)",
            f"S_m ({kind}, used)", "S posture" if kind != "posture" else "S motion"]
    other = "motion_similarity" if kind == "posture" else "posture_similarity"
    return _md_table(head, [[g.label, str(len(g.rows)), _pm(g.stat("distance")), _fallen_text(g),
                             _pm(g.stat("falls_per_trial"), 4), _pm(g.stat("e_m")),
                             _pm(g.stat("similarity"), 4), _pm(g.stat(other), 4)] for g in a.groups])


def _learning_lines(a: Analysis) -> list[str]:
    if not a.completed:
        return ["No learning update completed yet."]
    kind = a.similarity_kind
    P, M = a.num_parameters, a.num_policies
    mark = {k: " (used)" if k == kind else "" for k in ("posture", "motion")}
    lines = [f"Per update of the {P} learned parameters (M = {M} perturbed trials), mean over the "
             f"updates and the runs of each group; first -> last learning update "
             f"(0 -> {a.completed - 1}) for the perturbed trials. The SE is that of A+ - A- in E_L "
             f"units (mean over the parameters); S is over the non-fallen perturbed trials. "
             f"![learning signal]({LEARNING_FIGURE})", ""]
    head = ["group", "moved up", "moved down", "stayed", "SE(A+ - A-)", "fall fraction",
            f"S posture{mark['posture']}", f"S motion{mark['motion']}"]
    rows = []
    arrays = {f: a.rows(f) for f in ("moved_up", "moved_down", "stayed", "diff_se",
                                     "trials_fall_fraction", "trials_posture_upright",
                                     "trials_motion_upright")}

    def first_last(name, idx, digits):
        v = arrays[name][idx]
        return f"{_f(_nanmean(v[:, 0]), digits)} -> {_f(_nanmean(v[:, -1]), digits)}"

    for g in a.groups:
        idx = np.asarray(g.rows, int)
        rows.append([g.label] + [_f(_nanmean(arrays[f][idx]), 1)
                                 for f in ("moved_up", "moved_down", "stayed")]
                    + [_f(_nanmean(arrays["diff_se"][idx]), 4), first_last("trials_fall_fraction", idx, 3),
                       first_last("trials_posture_upright", idx, 4),
                       first_last("trials_motion_upright", idx, 4)])
    lines += _md_table(head, rows)
    w = min(CLIMB_WINDOW, a.completed)
    lines += ["", f"Does learning climb? Per run: the mean over the last {w} updates "
                  f"({a.completed - w}-{a.completed - 1}) minus update 0, of the mean E_L of the "
                  f"perturbed trials, of S_m ({kind}, used) of the current via-points' own trial "
                  f"where it did not fall, and of S_m of the non-fallen perturbed trials; mean ± "
                  f"standard error over the runs, and whether the rise exceeds 2 SE.", ""]
    climb_rows = []
    for g in a.groups:
        cells = [g.label]
        for name in ("trials_e_l", "current_upright_similarity", f"trials_{kind}_upright"):
            m, se = _climb(a, g, name, w)
            cells += [f"{m:+.4f} ± {_f(se, 4)}" if math.isfinite(m) else "n/a",
                      "n/a" if not math.isfinite(se) else ("yes" if m > 2 * se else "no")]
        climb_rows.append(cells)
    return lines + _md_table(["group", "E_L rise", "> 2 SE", f"current S_m ({kind}) rise", "> 2 SE",
                              f"perturbed S_m ({kind}) rise", "> 2 SE"], climb_rows)


def _climb(a: Analysis, g: Group, name: str, window: int) -> tuple[float, float]:
    """(mean over runs, standard error) of [mean of the last `window` updates - update 0].

    name "current_upright_similarity": the current via-points' S_m, NaN where that trial fell.
    """
    if name == "current_upright_similarity":
        v = np.where(a.rows("fell") > 0.5, np.nan, a.rows("similarity"))[np.asarray(g.rows, int)]
    else:
        v = a.rows(name)[np.asarray(g.rows, int)]
    if not v.shape[1]:
        return math.nan, math.nan
    rise = _nanmean(v[:, v.shape[1] - window:], axis=1) - v[:, 0]
    m, s, n = _mean_std(rise)
    return m, (s / math.sqrt(n) if n > 1 else math.nan)


def _control_lines(a: Analysis) -> list[str]:
    lines = [f"Each control keeps the E_L weights and fall penalty of its w_S but replaces S_m by "
             f"what it carries of falls alone. Final trial (learning update {a.num_updates}) and "
             f"falls per perturbed trial during learning, mean ± std over runs; Welch's t-test, "
             f"two-sided, 'differ' at p < {ALPHA:g}.", ""]
    head = ["w_S", "quantity", "w_S group", "control", "difference", "Welch p", "differ"]
    rows, verdicts = [], []
    quantities = (("distance", "final D (m)", 3), ("falls_per_trial", "falls per trial", 4),
                  ("similarity", f"final S_m ({a.similarity_kind})", 4))
    for c in a.controls:
        g = a.weight(c.w_s)
        if g is None:
            lines.append(f"- {c.label}: no w_S = {c.w_s:g} group to compare with.")
            continue
        differ = []
        for name, text, digits in quantities:
            p = welch(g.values(name), c.values(name))
            d = g.mean(name) - c.mean(name)
            says = "n/a (fewer than 2 runs)" if not math.isfinite(p) else ("yes" if p < ALPHA else "no")
            if math.isfinite(p) and p < ALPHA:
                differ.append(text)
            rows.append([f"{g.w_s:g}", text, _pm(g.stat(name), digits), _pm(c.stat(name), digits),
                         f"{d:+.{digits}f}" if math.isfinite(d) else "n/a", _p(p), says])
        tested = any(math.isfinite(welch(g.values(n), c.values(n))) for n, _, _ in quantities)
        if differ:
            says = ("the similarity term changes what is learned beyond its fall penalty in "
                    + ", ".join(differ) + ".")
        elif tested:
            says = (f"no difference from its fall-penalty control at p < {ALPHA:g}: here the bias "
                    "acts as the fall penalty it implies.")
        else:
            says = "not testable (a Welch test needs at least 2 runs in each group)."
        verdicts.append(f"- w_S = {g.w_s:g}: {says}")
    return lines + _md_table(head, rows) + [""] + verdicts


def _fit_lines(a: Analysis) -> list[str]:
    fit = a.doc.get("baseline_fit") or {}
    base = a.baseline
    if base is None:
        return ["No baseline in this run."]
    n = int(fit.get("completed_updates") or 0)
    if n == 0:
        return ["The baseline's fit has no recorded updates."]
    kind = a.similarity_kind
    lines = [f"The baseline's via-points were fitted to the demonstration (E = S_m, "
             f"{_kind_label(kind)}) over {n} of {fit.get('num_updates')} updates, "
             f"{len(fit.get('runs') or [])} runs. Before: S_m of the stock via-points (fit update 0). "
             f"After: S_m of the fitted via-points, their trial at learning update 0. Gain: after - "
             f"before per run, mean ± standard error over the runs.", ""]
    head = ["S", "before (stock)", "after (fitted)", "gain", "SE", "gain > 2 SE"]
    rows = []
    for name in ("similarity", "posture_similarity", "motion_similarity"):
        if name == f"{kind}_similarity":
            continue  # the same numbers as "similarity"
        fitted = _rows(a.doc, name, fit=True)
        before = fitted[:, 0] if fitted.size else np.full(len(base.rows), np.nan)
        after = base.values("start_" + name)
        gain = after - before if before.shape == after.shape else np.full(len(base.rows), np.nan)
        m, s, k = _mean_std(gain)
        se = s / math.sqrt(k) if k > 1 else math.nan
        label = {"similarity": f"S_m ({kind}, fitted)", "posture_similarity": "S posture",
                 "motion_similarity": "S motion"}[name]
        rows.append([label, _pm(_mean_std(before), 4), _pm(_mean_std(after), 4),
                     f"{m:+.4f}" if math.isfinite(m) else "n/a", _f(se, 4),
                     "n/a" if not math.isfinite(se) else ("yes" if m > 2 * se else "no")])
    lines += _md_table(head, rows)
    falls = _rows(a.doc, "cumulative_falls", fit=True)
    if falls.size:
        lines += ["", f"Perturbed trials fallen during the fit: {_pm(_mean_std(falls[:, -1]), 1)} per run "
                      "(not counted in the learning-phase falls)."]
    r = a.reachable
    if r and "posture" in r:
        gap = r["posture"] - r["stock_posture"]
        lines += ["", f"How far imitation can go: the highest posture S_m (Eq. 2) the robot's body can "
                      f"reach against this demonstration is {r['posture']:.4f} (each phase of the cycle "
                      f"retargeted kinematically, the learned joints within their ranges, balance ignored: "
                      f"an upper bound), against {r['stock_posture']:.4f} for the stock walk's cycle. "
                      f"So posture S_m has {gap:.4f} to gain at most; the motion kind (centred "
                      f"postures) is where a demonstration can still teach the walk something."]
    elif r:
        lines += ["", f"Highest reachable S_m: {r['message']}."]
    return lines


def reachable_of(run_dir) -> dict:
    """The highest posture S_m the robot's body can reach against the run's demonstration
    (:mod:`mjx_imitation.imitation_bound`), and the stock walk's, over one cycle: {"posture",
    "stock_posture"} or {"message": why it was not computed}."""
    from mjx_imitation import demonstration, imitation_bound, robot

    rd = rundir.RunDir(run_dir)
    try:
        setup = rundir.Setup.of(rd.read_config())
        demo = rd.load_demonstration()
    except (rundir.RunDirError, OSError, ValueError) as err:
        return {"message": f"not computed: {err}"}
    joints = [robot.JOINT_NAMES[j] for j in sorted(set(int(j) for j in setup.layout.joint_index))]
    bound = imitation_bound.reachable_similarity(demo.cycle, joints, setup.cfg.physics)
    stock = demonstration.stock_similarity(demo, setup.walk, setup.cfg.physics)
    return {"posture": bound.posture, "stock_posture": stock}


def robustness_of(run_dir, a: Analysis, grid_falls: Callable | None = None) -> dict:
    """The robustness of each group's best final walk: {"rows": [{group, run, seed, distance_m,
    fall_fraction}], "stock": fraction} or {"message": why it was not computed}.

    grid_falls(setup, theta [P] rad) -> the walk's replay over the config's robustness set
    (default: :func:`mjx_imitation.robustness.replay_theta`, a robustness.Replay) or a plain fall
    fraction; theta is the final checkpoint's (the exported via-points), the best run the one
    ``export`` picks (:func:`best_runs`).
    """
    if not a.finished:
        return {"message": "not computed: the run has no final trial yet"}
    stored = a.doc.get("robustness")
    if stored and grid_falls is None:  # replayed by training: nothing to simulate here
        return _stored_robustness(a, stored)
    if grid_falls is None:
        try:
            from mjx_imitation.robustness import replay_theta as grid_falls
        except ImportError as err:
            return {"message": f"not computed: mjx_imitation.robustness.replay_theta(setup, theta) is "
                               f"not available in this installation ({err})"}
    try:
        run = rundir.restore(run_dir)
    except rundir.RunDirError as err:
        return {"message": f"not computed: {err}"}
    if run.learning_update != a.num_updates:
        return {"message": f"not computed: the latest checkpoint is learning update "
                           f"{run.learning_update}, not the final {a.num_updates}"}
    def replayed(theta) -> dict:
        res = grid_falls(run.setup, np.asarray(theta))
        if hasattr(res, "fall_fraction"):  # robustness.Replay
            return {"fall_fraction": float(res.fall_fraction), "points": len(res.fell),
                    "fall_fraction_se": float(res.fall_fraction_se),
                    "set_distance_m": float(res.distance_mean), "set_distance_se_m": float(res.distance_se)}
        return {"fall_fraction": float(res), "points": None}

    theta = np.asarray(run.state["theta"])
    best = best_runs(a.doc)
    stock = replayed(run.setup.layout.theta0())
    out = {"stock": stock["fall_fraction"], "points": stock["points"], "stock_replay": stock, "rows": []}
    for g in a.groups:
        r = best[g.label]
        out["rows"].append({"group": g.label, "run": r, "seed": int(a.doc["runs"][r]["seed"]),
                            "distance_m": float(_final(a.doc, "distance")[r]),
                            "e_m": float(_final(a.doc, "e_m")[r]), **replayed(theta[r])})
    return out


def _stored_robustness(a: Analysis, stored: dict) -> dict:
    """robustness_of's rows from metrics.json's ``robustness`` (robustness.run_replays)."""
    per = stored["per_run"]
    best = best_runs(a.doc)
    rows = []
    for g in a.groups:
        r = best[g.label]
        rows.append({"group": g.label, "run": r, "seed": int(a.doc["runs"][r]["seed"]),
                     "distance_m": float(_final(a.doc, "distance")[r]), "e_m": float(_final(a.doc, "e_m")[r]),
                     "fall_fraction": per["fall_fraction"][r], "points": stored["conditions"],
                     "fall_fraction_se": per["fall_fraction_se"][r],
                     "set_distance_m": per["distance_mean_m"][r], "set_distance_se_m": per["distance_se_m"][r]})
    return {"stock": stored["stock"]["fall_fraction"], "points": stored["conditions"], "rows": rows}


def _robustness_lines(a: Analysis) -> list[str]:
    r = a.robustness
    if r is None:
        return ["Not computed (`write_report(..., robustness=False)`)."]
    if "message" in r:
        return [r["message"].capitalize() + "."]
    points = f" ({r['points']} conditions)" if r.get("points") else ""
    lines = [f"For the best final walk of each group (the run with the highest final E_M, the one "
             f"`export` picks), replayed in MuJoCo C for one trial over the config's robustness set"
             f"{points}: friction x servo gain x mass x control delay, each with its own start noise. "
             f"The stock walk falls in {_f(r['stock'], 3)} of them.", ""]

    def dist(x):
        if x.get("set_distance_m") is None:
            return "n/a"
        return f"{_f(x['set_distance_m'])} ± {_f(x['set_distance_se_m'])}"

    return lines + _md_table(["group", "run (seed)", "final D (m)", "final E_M (m)", "set falls", "set D (m)"],
                             [[x["group"], f"{x['run']} ({x['seed']})", _f(x["distance_m"]),
                               _f(x["e_m"]), _f(x["fall_fraction"], 3), dist(x)] for x in r["rows"]])


# ---------------------------------------------------------------------------------------------
# report.md


def _get(d, *keys, default=None):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def _config_lines(a: Analysis) -> list[str]:
    doc, cfg = a.doc, a.doc.get("config") or {}
    trial = doc.get("trial") or {}
    lines = [
        f"- M (perturbed via-point sets per update): {a.num_policies}",
        f"- learning updates: {a.completed} completed of {a.num_updates}",
        f"- runs: {len(doc['runs'])} in {len(a.groups)} groups; runs per group: "
        + ", ".join(f"{g.label} {len(g.rows)}" for g in a.groups),
        f"- w_S values: {', '.join(f'{g.w_s:g}' for g in a.proposed) or 'none'}; controls: "
        f"{', '.join(f'{g.w_s:g}' for g in a.controls) or 'none'}; baseline: "
        + ("yes" if a.baseline else "no"),
        f"- trial: {_get(cfg, 'trial', 'walking_steps', default='n/a')} walking steps, "
        f"{_f(trial.get('seconds'), 2)} s, {trial.get('control_steps', 'n/a')} control steps, "
        f"{trial.get('physics_steps', 'n/a')} physics steps",
    ]
    eps, eta = _get(cfg, "learning", "epsilon_deg"), _get(cfg, "learning", "eta_deg")
    if eps is not None:
        lines.append(f"- perturbation epsilon {eps} deg, step eta {eta} deg, step rule "
                     f"{_get(cfg, 'learning', 'step_rule', default='n/a')}; "
                     f"{a.num_parameters} learned parameters")
    if a.evaluation:
        lines.append("- evaluation: " + ", ".join(f"{k} = {v}" for k, v in a.evaluation.items()))
    if "seed" in cfg:
        lines.append(f"- seed: {cfg['seed']}")
    fit = doc.get("baseline_fit") or {}
    if fit.get("num_updates"):
        lines.append(f"- baseline fit: {fit.get('completed_updates')} of {fit.get('num_updates')} "
                     "updates")
    return lines


def _demo_lines(doc: dict) -> list[str]:
    d = doc.get("demonstration")
    if not isinstance(d, dict) or not d:
        return ["No demonstration summary in metrics.json."]
    names = {"source": "source", "start_s": "walking segment start (s)",
             "end_s": "walking segment end (s)", "period_s": "period tau_m (s)",
             "phase_frac": "phase alpha_m (fraction of the robot cycle)",
             "robot_period_s": "robot walking period (s)"}
    return [f"- {names.get(k, k)}: " + (_f(v) if isinstance(v, float) else
                                       (str(v) if v is not None else "n/a")) for k, v in d.items()]


def _timing_lines(a: Analysis) -> list[str]:
    t = a.doc.get("timing") or {}
    if not t:
        return ["No timing in metrics.json."]
    firsts = t.get("first_update_of_phase_s") or {}
    mean = t.get("mean_update_s")
    lines = [f"- device: {t.get('device', 'n/a')}" + (f" ({t['devices']})" if t.get("devices") else "")]
    for phase, seconds in firsts.items():
        lines.append(f"- first {phase} update (includes compiling): {_f(seconds, 2)} s")
    lines.append(f"- mean later update: {_f(mean, 3)}" + (" s" if mean is not None else ""))
    fit = a.doc.get("baseline_fit") or {}
    steps = a.completed + int(fit.get("completed_updates") or 0)
    if firsts and mean is not None and steps >= len(firsts):
        total = sum(firsts.values()) + mean * (steps - len(firsts))
        lines.append(f"- about {total:.1f} s for the {steps} updates done (fit and learning)")
    return lines


def _blocks(lines: list[str]) -> list[str]:
    """Evidence lines, blank lines between paragraphs and lists (so markdown keeps them apart)."""
    out: list[str] = []
    for line in lines:
        if out and (line.startswith("- ") != out[-1].startswith("- ") or not line.startswith("- ")):
            out.append("")
        out.append(line)
    return out + ([""] if out else [])


def render_markdown(a: Analysis) -> str:
    """report.md's text for an analysis (figures are linked by their file names)."""
    where = a.path.parent
    motion = _get(a.doc, "config", "motion")
    L = [f"# Imitation-learning report: {where.name or where}", ""]
    L += [f"Run directory `{where}`" + (f", motion `{motion}`" if motion else "")
          + f"; {a.completed} of {a.num_updates} learning updates"
          + (", final via-points measured." if a.finished else ", no final trial yet."), ""]
    if a.notes:
        L += [f"> {n}" for n in a.notes] + [""]
    frames = "all frames" if a.evaluation.get("similarity_frames") == "all" else "the frames before a fall"
    L += ["What is measured. Learning update u = 0 .. U names the via-points after u updates; u = "
          "0 is where learning starts (the stock walk, or the baseline's fitted one). Distance D, "
          "E_M and S_m at u < U are the trial of update u's via-points (their own unperturbed "
          "trial, before update u + 1's step); **every end-of-learning number is the trial of the "
          f"final via-points (u = U = {a.num_updates})**, the set that is checkpointed and "
          "exported. Falls are those of the M perturbed trials of each update, per trial. Group "
          "values are mean ± sample standard deviation over the runs (no ± with one run). S_m "
          f"is the configured kind ({_kind_label(a.similarity_kind)}) over {frames}.",
          ""]
    L += report_declared.declared_lines() + report_declared.verdict_lines(a.doc)
    L += ["## The single final trial, claim by claim (descriptive: it decides nothing)", "",
          "What the trial of the final via-points alone would say of each claim, with the numbers "
          "and the mechanism behind them; the verdicts above are the declared tests'.", "",
          "| # | claim | reading of the final trial |", "|---|---|---|"]
    L += [f"| {c.number} | {c.statement} | {c.verdict} |" for c in a.claims] + [""]
    for c in a.claims:
        L += [f"### Claim {c.number}: {c.statement}", "", f"**Reading of the final trial: {c.verdict}.**", ""]
        L += _blocks(c.evidence)
    L += ["## Groups at the end of learning", "",
          f"The final via-points' trial (learning update {a.num_updates}); falls per perturbed "
          f"trial over the learning.", ""]
    L += _end_table(a) + ["", f"![end of learning against w_S]({SUMMARY_FIGURE})", ""]
    L += ["## Learning you can see", ""] + _learning_lines(a) + [""]
    if a.controls:
        L += ["## Fall-penalty controls", ""] + _control_lines(a) + [""]
    L += ["## Baseline fit", ""] + _fit_lines(a) + [""]
    L += ["## Robustness", ""] + _robustness_lines(a) + [""]
    L += ["## Figures", "",
          "Small multiples: one panel per w_S (its fall-penalty control dashed in the same panel) "
          "and one for the conventional baseline; the mean over the runs with a band of ±1 "
          "standard deviation over runs, clipped to the valid range; x: learning update u, the "
          f"final via-points' trial at u = {a.num_updates} (diamond).", ""]
    L += [f"- {c.title}: ![{c.key}]({c.figure})" for c in CURVES] + [""]
    L += ["## Demonstration", ""] + _demo_lines(a.doc) + [""]
    L += ["## Configuration", ""] + _config_lines(a) + [""]
    L += ["## Timing", ""] + _timing_lines(a) + [""]
    return "\n".join(L)


def write_report(run_dir, *, robustness: bool | Callable = True) -> Path:
    """Draw the figures into run_dir and write run_dir/report.md; returns report.md's path.

    robustness: True to measure each group's best walk on the friction x servo-gain grid
      (:func:`robustness_of`; simulates), False to skip, or a ``grid_falls(setup, theta)``.
    Raises:
      rundir.RunDirError: metrics.json is missing or malformed (the message names the file).
    """
    out = Path(run_dir)
    if out.name == rundir.METRICS_FILE and not out.is_dir():
        out = out.parent
    a = analyse(out)
    if robustness is not False:
        a.robustness = robustness_of(out, a, None if robustness is True else robustness)
        if a.baseline is not None:
            a.reachable = reachable_of(out)
    draw_figures(a, out)
    path = out / REPORT_FILE
    rundir.write_text_atomic(path, render_markdown(a))
    return path
