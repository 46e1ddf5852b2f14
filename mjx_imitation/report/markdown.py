"""report.md's text: the declared tests and verdicts, the readings of the final trial, the groups,
the learning signal, the controls, the baseline's fit, the robustness, the configuration."""

from __future__ import annotations

import math

import numpy as np

from mjx_imitation.report import declared as report_declared
from mjx_imitation.report.analysis import Analysis, Group
from mjx_imitation.report.figures import LEARNING_FIGURE, SUMMARY_FIGURE
from mjx_imitation.report.readings import ALPHA, CLIMB_WINDOW
from mjx_imitation.report.stats import _mean_std, _nanmean, welch
from mjx_imitation.report.text import _f, _fallen_text, _kind_label, _kinds, _md_table, _p, _pm
from mjx_imitation.rundir.results import CURVES
from mjx_imitation.rundir.results import rows as _rows


def _end_table(a: Analysis) -> list[str]:
    kind = a.similarity_kind
    others = [k for k in _kinds(a) if k.name != kind]
    head = ["group", "runs", "D (m)", "final trials fell", "falls per trial (learning)", "E_M (m)",
            f"S_m ({kind}, used)", *(k.column for k in others)]
    return _md_table(head, [[g.label, str(len(g.rows)), _pm(g.stat("distance")), _fallen_text(g),
                             _pm(g.stat("falls_per_trial"), 4), _pm(g.stat("e_m")),
                             _pm(g.stat("similarity"), 4), *(_pm(g.stat(k.field), 4) for k in others)]
                            for g in a.groups])


def _learning_lines(a: Analysis) -> list[str]:
    if not a.completed:
        return ["No learning update completed yet."]
    kind = a.similarity_kind
    P, M = a.num_parameters, a.num_policies
    measured = _kinds(a)
    lines = [f"Per update of the {P} learned parameters (M = {M} perturbed trials), mean over the "
             f"updates and the runs of each group; first -> last learning update "
             f"(0 -> {a.completed - 1}) for the perturbed trials. The SE is that of A+ - A- in E_L "
             f"units (mean over the parameters); S is over the non-fallen perturbed trials. "
             f"![learning signal]({LEARNING_FIGURE})", ""]
    head = ["group", "moved up", "moved down", "stayed", "SE(A+ - A-)", "fall fraction",
            *(k.column + (" (used)" if k.name == kind else "") for k in measured)]
    rows = []
    arrays = {f: a.rows(f) for f in ("moved_up", "moved_down", "stayed", "diff_se", "trials_fall_fraction",
                                     *(k.upright_field for k in measured))}

    def first_last(name, idx, digits):
        v = arrays[name][idx]
        return f"{_f(_nanmean(v[:, 0]), digits)} -> {_f(_nanmean(v[:, -1]), digits)}"

    for g in a.groups:
        idx = np.asarray(g.rows, int)
        rows.append([g.label] + [_f(_nanmean(arrays[f][idx]), 1)
                                 for f in ("moved_up", "moved_down", "stayed")]
                    + [_f(_nanmean(arrays["diff_se"][idx]), 4), first_last("trials_fall_fraction", idx, 3)]
                    + [first_last(k.upright_field, idx, 4) for k in measured])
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
    labels = {"similarity": f"S_m ({kind}, fitted)", **{k.field: k.column for k in _kinds(a)}}
    for name, label in labels.items():
        if name == f"{kind}_similarity":
            continue  # the same numbers as "similarity"
        fitted = _rows(a.doc, name, fit=True)
        before = fitted[:, 0] if fitted.size else np.full(len(base.rows), np.nan)
        after = base.values("start_" + name)
        gain = after - before if before.shape == after.shape else np.full(len(base.rows), np.nan)
        m, s, k = _mean_std(gain)
        se = s / math.sqrt(k) if k > 1 else math.nan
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


def _robustness_lines(a: Analysis) -> list[str]:
    r = a.robustness
    if r is None:
        return ["Not computed (`write_report(..., robustness=False)`)."]
    if "message" in r:
        return [r["message"][:1].upper() + r["message"][1:] + "."]
    points = f" ({r['points']} conditions)" if r.get("points") else ""
    lines = [f"For the best final walk of each group (the run with the highest E_M over this set of "
             f"those that did not fall in their final trial, the one `export` picks), replayed in MuJoCo C for one trial over the config's robustness set"
             f"{points}: friction x servo gain x mass x control delay, each with its own start noise. "
             f"The stock walk falls in {_f(r['stock'], 3)} of them.", ""]

    def dist(x):
        if x.get("set_distance_m") is None:
            return "n/a"
        return f"{_f(x['set_distance_m'])} ± {_f(x['set_distance_se_m'])}"

    set_e_m = lambda x: "n/a" if x.get("set_e_m") is None else _f(x["set_e_m"])
    return lines + _md_table(["group", "run (seed)", "final D (m)", "final E_M (m)", "set falls", "set D (m)",
                              "set E_M (m)"],
                             [[x["group"], f"{x['run']} ({x['seed']})", _f(x["distance_m"]),
                               _f(x["e_m"]), _f(x["fall_fraction"], 3), dist(x), set_e_m(x)] for x in r["rows"]])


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
