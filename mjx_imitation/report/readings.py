"""The single final trial's reading of each claim of the paper's Sec. 5.2 (descriptive).

What the trial of the final via-points alone would say of each claim, with the numbers and the
mechanism behind them. It decides nothing: the verdicts are the declared tests'
(:mod:`mjx_imitation.claims`). Each ``_claim_*`` reads an :class:`~mjx_imitation.report.analysis.Analysis`
and returns a :class:`Claim`; :func:`readings` gives all six.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mjx_imitation.report.stats import _nanmean, _spearman_lower, welch
from mjx_imitation.report.text import (_f, _fallen_text, _final_text, _gains, _kind_label, _not_finished,
                                       _p, _pm, _ws_label)

if TYPE_CHECKING:
    from mjx_imitation.report.analysis import Analysis, Group

SPEARMAN_SUPPORT = -0.7      # claim 2 is supported at a rank correlation this negative or more
FAR_MORE_RATIO = 2.0         # claim 3: "far more often" = at least twice the falls per trial
ALPHA = 0.05                 # "differ": Welch's two-sided p below this
CLIMB_WINDOW = 10            # "learning climbs": the last 10 updates against update 0
_TOL = 1e-6                  # w_S are stored as float32

SUPPORTED, NOT_SUPPORTED = "supported", "not supported"


def _inconclusive(why: str) -> str:
    return f"inconclusive ({why})"


@dataclass
class Claim:
    """One statement of the paper's section 5.2 and what this run says about it."""

    number: int
    statement: str
    verdict: str            # "supported", "not supported" or "inconclusive (why)"
    evidence: list[str]     # lines of markdown with the numbers and the mechanism


def readings(a: "Analysis") -> list[Claim]:
    """The six claims' readings of the final trial."""
    return [_claim_distance(a), _claim_falls_trend(a), _claim_baseline_falls(a),
            _claim_similarity(a), _claim_baseline_distance(a), _claim_full_imitation(a)]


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
