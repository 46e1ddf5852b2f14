"""report.md's declared analysis, as markdown: the tests stated first, then their verdicts.

Renders :mod:`mjx_imitation.claims` (the tests, the one verdict rule, Holm's correction, the gates,
the controls against their w_S); it computes nothing itself.
"""

from __future__ import annotations

import math

from mjx_imitation import claims


def _p(p: float) -> str:
    if p is None or not math.isfinite(p):
        return "n/a"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def _num(x: float, digits: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def declared_lines() -> list[str]:
    """The tests as declared, before any result."""
    L = ["## Declared tests", "",
         "Fixed before the data (mjx_imitation/claims.py) and the same for every sweep:", "",
         f"- **End of learning** of a run: the mean over its last {claims.END_WINDOW} learning updates of the "
         "trial of its current via-points. The single final trial is shown further down; it decides nothing.",
         "- **Falls during learning**: a run's perturbed trials that fell over the whole learning, per trial.",
         f"- **Groups**: the paper names w_S = {claims.DECLARED_WEIGHT} as its best weight, so it is the interior "
         "weight of every comparison; the endpoints are w_S = 0 and 1; the conventional method is the baseline.",
         "- **Tests**: one-sided Welch t-tests between groups (runs are the samples), one-sided one-sample "
         "t-tests of per-run changes, Spearman's rank correlation over runs. A claim made of several "
         "comparisons holds only if all do (its p is their largest); it is refuted if any one is "
         "significant the other way.",
         f"- **Significance**: alpha = {claims.ALPHA}, Holm's correction over the claims of a family (the "
         "paper's six; beyond the paper, a second family).",
         f"- **Minimum evidence**: a comparison of falls needs at least {claims.MIN_FALLS} falls pooled over its "
         "groups; samples with no variance or fewer than 2 runs are no evidence.",
         "- **One rule**: *supported* when the Holm-adjusted p is below alpha; *not supported* when the "
         "refuting p is; *inconclusive* otherwise; *no evidence* when a gate fails.", ""]
    return L


def family_lines(title: str, cs: list) -> list[str]:
    L = [title, "", "| # | claim | declared test | comparisons | p (Holm) | refuting p (Holm) | verdict |",
         "|---|---|---|---|---|---|---|"]
    for c in cs:
        comps = "; ".join(f"{t.text}: {_num(t.estimate)}" + (f" (p {_p(t.p)})" if t.no_evidence is None else
                                                               f" ({t.no_evidence})") for t in c.tests)
        verdict = c.verdict + (f" ({c.why})" if c.why else "")
        L.append(f"| {c.number} | {c.statement} | {c.declared} | {comps} | {_p(c.p_holm)} | "
                 f"{_p(c.p_reverse_holm)} | **{verdict}** |")
    return L + [""]


def verdict_lines(doc: dict) -> list[str]:
    """The verdicts of both families, the controls against their w_S and the gates."""
    L = family_lines("## Verdicts of the declared tests", claims.paper_claims(doc))
    L += family_lines("## Beyond the paper (same rule, its own Holm family)", claims.robustness_claims(doc))
    ctrl = claims.control_differences(doc)
    if ctrl:
        L += ["## w_S against its fall-penalty control", "",
              f"Difference w_S - control of the end-of-learning means (last {claims.END_WINDOW} updates), "
              "with its 95% Welch interval; and whether the control's trial E_L moved over learning by "
              "more than 2 SE (a control that cannot learn compares learning with not learning).", "",
              "| w_S | falls per perturbed trial | D (m) | S_m | control's E_L change ± SE | moved |",
              "|---|---|---|---|---|---|"]
        for r in ctrl:
            cell = lambda v: f"{_num(v[0])} [{_num(v[1])}, {_num(v[2])}]"
            m, se = r["control_e_l_change"]
            L.append(f"| {r['w_s']:g} | {cell(r['falls_per_trial'])} | {cell(r['distance'])} | "
                     f"{cell(r['similarity'])} | {_num(m)} ± {_num(se)} | {'yes' if r['control_e_l_moved'] else 'no'} |")
        L.append("")
    b = claims.baseline_before_learning(doc)
    if b is not None:
        pm = lambda v: f"{_num(v[0])} ± {_num(v[1])}"
        L += ["## The baseline before learning, and at matched distance", "",
              "| walk before learning (update 0) | D (m) | falls per perturbed trial | S_m |", "|---|---|---|---|"]
        for name, key in (("the baseline's fitted walk", "fitted"), ("the stock walk", "stock")):
            v = b[key]
            L.append(f"| {name} | {pm(v.get('distance_m', (math.nan,) * 2))} | "
                     f"{pm(v.get('fall_fraction', (math.nan,) * 2))} | {pm(v.get('similarity', (math.nan,) * 2))} |")
        L.append("")
        if "matched" in b:
            m = b["matched"]
            L += [f"At matched distance: over the proposed method's runs, falls per perturbed trial during "
                  f"learning = {_num(m['intercept'])} + {_num(m['slope_per_m'])} x D (end of learning, m). "
                  f"The baseline falls {pm(m['residual'])} per trial more than its own D predicts "
                  f"(two-sided p {_p(m['p'])}): a positive excess is falling more than a walk of its "
                  "distance does; near 0, its falls are those of its speed.", ""]
    g = claims.gates(doc)
    if g:
        names = {"stock_fall_rate": "the stock walk's fall rate at update 0 within 5-30%",
                 "similarity_rise_w1": "S_m at w_S = 1 rises by more than 2 SE",
                 "baseline_fit_similarity_gain": "the baseline's fit raises S_m by more than 2 SE",
                 "controls_e_l_moved": "every control's trial E_L moves by more than 2 SE"}
        L += ["## Preconditions", "", "What a sweep must show before its verdicts mean much:", "",
              "| precondition | value | met |", "|---|---|---|"]
        for key, (value, se, met) in g.items():
            shown = _num(value, 4) + (f" ± {_num(se, 4)}" if se is not None else "")
            L.append(f"| {names[key]} | {shown} | {'yes' if met else 'no'} |")
        L.append("")
    return L
