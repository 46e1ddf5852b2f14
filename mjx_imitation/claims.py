"""The declared analysis of a sweep: each claim of the paper's Sec. 5.2 as a test fixed in advance.

Every claim is a directional hypothesis about fixed groups and a fixed statistic, declared here
before any data is read, and judged by one rule (:func:`verdicts`):

* **End of learning** of a run is the mean over its last :data:`END_WINDOW` learning updates of
  the trial of its current via-points (``per_run`` of metrics.json), not the single final trial
  (which stays visible in the report but decides nothing). **Falls during learning** of a run are
  its perturbed trials' falls over the whole learning phase, per trial (``cumulative_falls`` over
  U x M). **Start** is learning update 0.
* **Groups**: the paper names w_S = 0.6 as its best weight, so the interior weight of every
  comparison is w_S = 0.6 (:data:`DECLARED_WEIGHT`), never the best of the sweep; the endpoints are
  w_S = 0 and w_S = 1; the conventional method is the baseline group.
* **Tests**: one-sided Welch t-tests between groups (runs as samples), one-sided one-sample t-tests
  of per-run changes, and Spearman's rank correlation over runs (t approximation). A claim made of
  several comparisons that must all hold is an intersection-union test: its p is the largest of
  theirs; it is refuted when any one comparison is significant the other way (that family's p is
  the smallest, times the number of comparisons).
* **Significance**: alpha = :data:`ALPHA`, with Holm's correction over the claims of a family (the
  paper's six; beyond the paper, a second family), separately for "supported" and "refuted".
* **Minimum evidence**: a comparison of falls needs at least :data:`MIN_FALLS` falls pooled over
  its groups; a comparison whose samples have no variance, or fewer than 2 runs, has no evidence.
* **Verdict**: ``supported`` when the Holm-adjusted p is below alpha; ``not supported`` when the
  refuting p is; ``inconclusive`` otherwise; ``no evidence`` when a gate fails. The same rule for
  every claim.

Pure: numpy and scipy.stats on a metrics.json document; nothing is simulated here.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

ALPHA = 0.05
END_WINDOW = 10
MIN_FALLS = 30
DECLARED_WEIGHT = 0.6
_TOL = 1e-6

SUPPORTED, NOT_SUPPORTED, INCONCLUSIVE, NO_EVIDENCE = "supported", "not supported", "inconclusive", "no evidence"


# ---------------------------------------------------------------------------------------------
# what the tests read from a metrics.json document


@dataclass
class Runs:
    """Per-run figures of a metrics.json document, [R] each, and the group of each run."""

    labels: list
    w_s: np.ndarray
    kind: list                      # "proposed", "control", "baseline"
    end: dict                       # field -> [R]: mean over the last END_WINDOW updates
    start: dict                     # field -> [R]: learning update 0
    falls: np.ndarray               # [R] perturbed trials fallen during learning
    trials: int                     # perturbed trials per run during learning
    completed: int                  # learning updates completed

    def rows(self, label: str) -> np.ndarray:
        return np.asarray([i for i, lab in enumerate(self.labels) if lab == label], int)

    def weight(self, w_s: float, kind: str = "proposed") -> np.ndarray:
        return np.asarray([i for i in range(len(self.labels))
                           if self.kind[i] == kind and abs(self.w_s[i] - w_s) < _TOL], int)

    @property
    def falls_per_trial(self) -> np.ndarray:
        return self.falls / self.trials if self.trials else np.full(len(self.labels), np.nan)


def runs_of(doc: dict) -> Runs:
    """The per-run figures of a metrics.json document."""
    runs = doc["runs"]
    per_run = doc["per_run"]
    completed = int(doc.get("completed_updates", 0))
    window = max(1, min(END_WINDOW, completed))
    end, start = {}, {}
    for name in ("distance", "similarity", "e_m", "e_l", "fell", "trials_e_l", "trials_fall_fraction"):
        if name not in per_run:
            continue
        a = np.asarray(per_run[name], float).reshape(len(runs), -1)
        end[name] = np.nanmean(a[:, -window:], axis=1) if a.shape[1] else np.full(len(runs), np.nan)
        start[name] = a[:, 0] if a.shape[1] else np.full(len(runs), np.nan)
    cum = np.asarray(per_run.get("cumulative_falls", [[]] * len(runs)), float).reshape(len(runs), -1)
    falls = cum[:, -1] if cum.shape[1] else np.zeros(len(runs))
    M = int(doc["config"]["learning"]["num_policies"])
    kind = ["baseline" if r["baseline"] else "control" if r.get("control") else "proposed" for r in runs]
    w_s = np.asarray([r["control_w_s"] if r.get("control") else r["w_s"] for r in runs], float)
    return Runs([r["group"] for r in runs], w_s, kind, end, start, falls, completed * M, completed)


# ---------------------------------------------------------------------------------------------
# one-sided tests


@dataclass
class Test:
    """One comparison: its statistic, the p of the claimed direction and of the opposite one, or
    why it has no evidence."""

    text: str
    estimate: float = math.nan
    p: float = math.nan
    p_reverse: float = math.nan
    no_evidence: str | None = None


def _finite(x) -> np.ndarray:
    x = np.asarray(x, float).ravel()
    return x[np.isfinite(x)]


def greater(a, b, text: str) -> Test:
    """H: mean(a) > mean(b), Welch's one-sided t-test (runs as samples)."""
    from scipy import stats

    a, b = _finite(a), _finite(b)
    diff = float(a.mean() - b.mean()) if a.size and b.size else math.nan
    if a.size < 2 or b.size < 2:
        return Test(text, diff, no_evidence=f"fewer than 2 runs ({a.size} and {b.size})")
    if a.std() == 0 and b.std() == 0:
        if diff == 0:
            return Test(text, diff, no_evidence="both groups are constant and equal")
        return Test(text, diff, 0.0 if diff > 0 else 1.0, 1.0 if diff > 0 else 0.0)
    with warnings.catch_warnings():  # nearly constant samples: scipy warns, the p is still defined
        warnings.simplefilter("ignore", RuntimeWarning)
        t = stats.ttest_ind(a, b, equal_var=False, alternative="greater")
    return Test(text, diff, float(t.pvalue), float(1.0 - t.pvalue))


def positive(x, text: str) -> Test:
    """H: mean(x) > 0, one-sample one-sided t-test."""
    from scipy import stats

    x = _finite(x)
    m = float(x.mean()) if x.size else math.nan
    if x.size < 2:
        return Test(text, m, no_evidence=f"fewer than 2 runs ({x.size})")
    if x.std() == 0:
        if m == 0:
            return Test(text, m, no_evidence="no run changed")
        return Test(text, m, 0.0 if m > 0 else 1.0, 1.0 if m > 0 else 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        t = stats.ttest_1samp(x, 0.0, alternative="greater")
    return Test(text, m, float(t.pvalue), float(1.0 - t.pvalue))


def negative_correlation(x, y, text: str) -> Test:
    """H: Spearman's rho(x, y) < 0 over the runs (t approximation, n - 2 degrees of freedom)."""
    from scipy import stats

    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size < 3:
        return Test(text, no_evidence=f"fewer than 3 runs ({x.size})")
    if np.all(y == y[0]) or np.all(x == x[0]):
        return Test(text, no_evidence="no variance")
    rho = float(stats.spearmanr(x, y).statistic)
    n = x.size
    if abs(rho) >= 1.0:
        return Test(text, rho, 0.0 if rho < 0 else 1.0, 1.0 if rho < 0 else 0.0)
    t = rho * math.sqrt((n - 2) / (1 - rho * rho))
    p = float(stats.t.cdf(t, n - 2))
    return Test(text, rho, p, 1.0 - p)


def falls_gate(test: Test, pooled_falls: float) -> Test:
    """The minimum-evidence gate of a comparison of falls."""
    if test.no_evidence is None and pooled_falls < MIN_FALLS:
        test.no_evidence = f"{pooled_falls:.0f} falls pooled, fewer than {MIN_FALLS}"
    return test


# ---------------------------------------------------------------------------------------------
# claims and the verdict rule


@dataclass
class Claim:
    """A declared claim: its comparisons (all must hold), their combined p values, its verdict."""

    number: str
    statement: str
    declared: str                    # the test, in words, fixed before the data
    tests: list = field(default_factory=list)
    p: float = math.nan              # intersection-union p of the claimed direction
    p_reverse: float = math.nan      # p that some comparison goes the other way
    p_holm: float = math.nan
    p_reverse_holm: float = math.nan
    verdict: str = INCONCLUSIVE
    why: str = ""

    def combine(self) -> "Claim":
        gated = [t for t in self.tests if t.no_evidence]
        if gated or not self.tests:
            self.why = "; ".join(f"{t.text}: {t.no_evidence}" for t in gated) or "no comparison"
            return self
        self.p = float(np.max([t.p for t in self.tests]))  # NaN propagates: no p, inconclusive
        self.p_reverse = float(min(1.0, len(self.tests) * np.min([t.p_reverse for t in self.tests])))
        return self


def holm(p_values) -> list[float]:
    """Holm's step-down adjusted p values over the whole family: a claim without a p (NaN: no
    evidence) still counts in the family's size, as if its p were 1, and stays NaN."""
    p = np.asarray(p_values, float)
    idx = [i for i in np.argsort(np.where(np.isfinite(p), p, np.inf)) if np.isfinite(p[i])]
    m = len(p)
    out = np.full(p.shape, np.nan)
    running = 0.0
    for rank, i in enumerate(idx):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out.tolist()


def verdicts(claims: list[Claim]) -> list[Claim]:
    """Holm over the family, then the one rule (module docstring)."""
    for c in claims:
        c.combine()
    for c, ph in zip(claims, holm([c.p for c in claims])):
        c.p_holm = ph
    for c, ph in zip(claims, holm([c.p_reverse for c in claims])):
        c.p_reverse_holm = ph
    for c in claims:
        if c.why:
            c.verdict = NO_EVIDENCE
        elif c.p_holm < ALPHA:
            c.verdict = SUPPORTED
        elif c.p_reverse_holm < ALPHA:
            c.verdict = NOT_SUPPORTED
        else:
            c.verdict = INCONCLUSIVE
    return claims


def _missing(r: Runs, **groups) -> str | None:
    absent = [name for name, rows in groups.items() if len(rows) == 0]
    return f"no {' and no '.join(absent)} group" if absent else None


def _claim(number, statement, declared, tests=None, missing=None) -> Claim:
    c = Claim(str(number), statement, declared, tests or [])
    if missing:
        c.tests = [Test(missing, no_evidence="missing")]
    return c


def paper_claims(doc: dict) -> list[Claim]:
    """The paper's six claims (Sec. 5.2) under the declared tests, with verdicts."""
    r = runs_of(doc)
    w0, wd, w1, base = r.weight(0.0), r.weight(DECLARED_WEIGHT), r.weight(1.0), r.rows("baseline")
    D, S = r.end.get("distance"), r.end.get("similarity")
    fpt = r.falls_per_trial
    proposed = np.asarray([i for i in range(len(r.labels)) if r.kind[i] == "proposed"], int)
    claims = []

    m = _missing(r, **{"w_S = 0": w0, "w_S = 0.6": wd, "w_S = 1": w1})
    claims.append(_claim(1, "Learning with 0 < w_S < 1 walks farther than with w_S = 0 or w_S = 1 (Fig. 11).",
                         "end-of-learning D: w_S = 0.6 > w_S = 0 and w_S = 0.6 > w_S = 1 (Welch, one-sided)",
                         None if m else [greater(D[wd], D[w0], "D(0.6) > D(0)"),
                                         greater(D[wd], D[w1], "D(0.6) > D(1)")], m))

    pooled = float(np.sum(r.falls[proposed])) if proposed.size else 0.0
    claims.append(_claim(2, "Falls during learning decrease as w_S grows (Fig. 12(b)).",
                         "Spearman's rho(w_S, falls per perturbed trial during learning) < 0 over the "
                         f"proposed method's runs; at least {MIN_FALLS} falls pooled",
                         [falls_gate(negative_correlation(r.w_s[proposed], fpt[proposed], "rho < 0"), pooled)]
                         if proposed.size else None, None if proposed.size else "no proposed-method group"))

    m = _missing(r, baseline=base, **{"w_S = 0.6": wd})
    tests = None
    if not m:
        tests = [falls_gate(greater(fpt[base], fpt[wd], "falls(baseline) > falls(0.6)"),
                            float(np.sum(r.falls[base]) + np.sum(r.falls[wd])))]
    claims.append(_claim(3, "The conventional baseline falls more often during learning than the proposed method "
                            "(Fig. 12).",
                         f"falls per perturbed trial during learning: baseline > w_S = 0.6 (Welch, one-sided); "
                         f"at least {MIN_FALLS} falls pooled", tests, m))

    m = _missing(r, **{"w_S = 0.6": wd, "w_S = 1": w1})
    tests = None
    if not m:
        dS = S - r.start["similarity"]
        tests = [positive(-dS[wd], "S falls at w_S = 0.6"), positive(dS[w1], "S rises at w_S = 1")]
    claims.append(_claim(4, "The similarity S decreases during learning for every curve except w_S = 1 (Fig. 14).",
                         "S_m change (end of learning - update 0): < 0 at w_S = 0.6 and > 0 at w_S = 1 "
                         "(one-sample t, one-sided)", tests, m))

    m = _missing(r, baseline=base, **{"w_S = 0": w0, "w_S = 0.6": wd})
    claims.append(_claim(5, "The conventional baseline walks farther than the proposed method (Fig. 11).",
                         "end-of-learning D: baseline > w_S = 0.6 and baseline > w_S = 0 (Welch, one-sided)",
                         None if m else [greater(D[base], D[wd], "D(baseline) > D(0.6)"),
                                         greater(D[base], D[w0], "D(baseline) > D(0)")], m))

    m = _missing(r, **{"w_S = 0.6": wd, "w_S = 1": w1})
    tests = None
    if not m:
        tests = [greater(D[wd], D[w1], "D(0.6) > D(1)"),
                 positive(D[w1] - r.start["distance"][w1], "D(1) rises over learning")]
    claims.append(_claim(6, "w_S = 1 walks shorter than the other weights, yet farther than at the beginning "
                            "of learning (Fig. 11).",
                         "end-of-learning D: w_S = 0.6 > w_S = 1, and w_S = 1's D - update 0's D > 0",
                         tests, m))
    return verdicts(claims)


def robustness_claims(doc: dict) -> list[Claim]:
    """Beyond the paper, the same rule on E_M and on the robustness set (``doc["robustness"]``,
    stored by training): does imitation give walks that survive the robustness set better?"""
    r = runs_of(doc)
    w0, wd = r.weight(0.0), r.weight(DECLARED_WEIGHT)
    claims = []
    m = _missing(r, **{"w_S = 0": w0, "w_S = 0.6": wd})
    E = r.end.get("e_m")
    claims.append(_claim("B1", "Imitation (w_S = 0.6) ends with a better E_M than w_S = 0.",
                         "end-of-learning E_M: w_S = 0.6 > w_S = 0 (Welch, one-sided)",
                         None if m or E is None else [greater(E[wd], E[w0], "E_M(0.6) > E_M(0)")], m))
    rob = (doc.get("robustness") or {}).get("per_run")
    if rob is None:
        claims.append(_claim("B2", "Imitation's final walks fall less often over the robustness set.",
                             "robustness-set fall fraction of the final walk: w_S = 0.6 < w_S = 0",
                             missing="no robustness replay in metrics.json"))
    else:
        ff = np.asarray(rob["fall_fraction"], float)
        n = int(doc["robustness"]["conditions"])
        pooled = float(np.sum(ff[w0]) * n + np.sum(ff[wd]) * n)
        claims.append(_claim("B2", "Imitation's final walks fall less often over the robustness set.",
                             "robustness-set fall fraction of the final walk: w_S = 0.6 < w_S = 0 (Welch, "
                             f"one-sided); at least {MIN_FALLS} falls pooled",
                             None if m else [falls_gate(greater(ff[w0], ff[wd], "falls(0) > falls(0.6)"), pooled)], m))
    return verdicts(claims)


RANDOMIZED_DISTANCE_MARGIN = 0.9  # "at equal distance": randomised walks keep >= 90% of the plain D


def randomization_claims(plain: dict, randomized: dict) -> list[Claim]:
    """Domain randomisation while learning against plain learning: two metrics.json documents of
    the same launch but ``randomize.enabled``, each with its robustness replay stored by training.

    Declared: w_S = DECLARED_WEIGHT in both; each run's final walk replayed over the robustness
    set; R1 holds when the randomised runs' fall fraction over the set is below the plain runs'
    (Welch, one-sided; at least MIN_FALLS falls pooled) and their mean distance over the set is
    above RANDOMIZED_DISTANCE_MARGIN x the plain runs' (non-inferiority, Welch one-sided): fewer
    falls at no real cost in distance. Its own family of one."""
    docs = {"plain": plain, "randomised": randomized}
    rows, figures = {}, {}
    for name, doc in docs.items():
        r = runs_of(doc)
        rows[name] = r.weight(DECLARED_WEIGHT)
        rob = (doc.get("robustness") or {}).get("per_run")
        figures[name] = None if rob is None else (np.asarray(rob["fall_fraction"], float),
                                                  np.asarray(rob["distance_mean_m"], float),
                                                  int(doc["robustness"]["conditions"]))
    statement = ("Learning under domain randomisation gives final walks that fall less often over the "
                 "robustness set, at no more than 10% less distance over it.")
    declared = (f"w_S = {DECLARED_WEIGHT}, final walks over the robustness set: fall fraction randomised < plain "
                f"(Welch, one-sided; at least {MIN_FALLS} falls pooled) and distance randomised > "
                f"{RANDOMIZED_DISTANCE_MARGIN} x plain (Welch, one-sided)")
    missing = [f"no robustness replay in the {n} runs" for n, f in figures.items() if f is None]
    missing += [f"no w_S = {DECLARED_WEIGHT} group in the {n} runs" for n, i in rows.items() if len(i) == 0]
    if missing:
        return verdicts([_claim("R1", statement, declared, missing="; ".join(missing))])
    (fp, dp, n_p), (fr, dr, n_r) = figures["plain"], figures["randomised"]
    ip, ir = rows["plain"], rows["randomised"]
    pooled = float(np.sum(fp[ip]) * n_p + np.sum(fr[ir]) * n_r)
    tests = [falls_gate(greater(fp[ip], fr[ir], "falls(plain) > falls(randomised)"), pooled),
             greater(dr[ir], RANDOMIZED_DISTANCE_MARGIN * dp[ip], f"D(randomised) > {RANDOMIZED_DISTANCE_MARGIN} D(plain)")]
    return verdicts([_claim("R1", statement, declared, tests)])


def control_differences(doc: dict) -> list[dict]:
    """w_S against its fall-penalty control: the difference of end-of-learning falls per trial
    (the perturbed trials of the last updates), D and S_m, each with a 95% Welch interval, and
    whether each control's trial E_L moved over learning by more than 2 SE."""
    from scipy import stats

    r = runs_of(doc)
    out = []
    for ws in sorted({float(w) for w, k in zip(r.w_s, r.kind) if k == "control"}):
        prop, ctrl = r.weight(ws), r.weight(ws, "control")
        row = {"w_s": ws, "runs": (int(prop.size), int(ctrl.size))}
        for name, values in (("falls_per_trial", r.end.get("trials_fall_fraction")), ("distance", r.end.get("distance")),
                             ("similarity", r.end.get("similarity"))):
            a, b = _finite(values[prop]), _finite(values[ctrl])
            row[name] = _diff_ci(a, b, stats)
        moved = r.end["trials_e_l"][ctrl] - r.start["trials_e_l"][ctrl]
        se = float(np.std(moved, ddof=1) / math.sqrt(moved.size)) if moved.size > 1 else math.nan
        row["control_e_l_change"] = (float(np.mean(moved)), se)
        row["control_e_l_moved"] = bool(np.isfinite(se) and abs(np.mean(moved)) > 2 * se)
        out.append(row)
    return out


def _diff_ci(a, b, stats) -> tuple[float, float, float]:
    """(difference of means, lower, upper) of the 95% Welch interval; NaNs where undefined."""
    if a.size < 2 or b.size < 2:
        return (float(a.mean() - b.mean()) if a.size and b.size else math.nan, math.nan, math.nan)
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    d = float(a.mean() - b.mean())
    se = math.sqrt(va + vb)
    if se == 0:
        return d, d, d
    dof = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    h = float(stats.t.ppf(0.975, dof) * se)
    return d, d - h, d + h


def gates(doc: dict) -> dict:
    """The preconditions a full-scale sweep must show before its verdicts mean anything, each
    (value, SE or None, met): the stock walk's fall rate at update 0 within 5-30%; S_m at w_S = 1
    rising by more than 2 SE; the baseline's fit raising S_m by more than 2 SE; every control's
    trial E_L moving by more than 2 SE."""
    r = runs_of(doc)
    out = {}
    stock = np.asarray([i for i in range(len(r.labels)) if r.kind[i] != "baseline"], int)
    if stock.size and "trials_fall_fraction" in r.start:
        rate = float(np.mean(r.start["trials_fall_fraction"][stock]))
        out["stock_fall_rate"] = (rate, None, 0.05 <= rate <= 0.30)
    w1 = r.weight(1.0)
    if w1.size > 1:
        dS = r.end["similarity"][w1] - r.start["similarity"][w1]
        se = float(np.std(dS, ddof=1) / math.sqrt(dS.size))
        out["similarity_rise_w1"] = (float(dS.mean()), se, bool(dS.mean() > 2 * se))
    fit = (doc.get("baseline_fit") or {}).get("per_run") or {}
    base = r.rows("baseline")
    if base.size > 1 and fit.get("similarity"):
        s = np.asarray(fit["similarity"], float).reshape(base.size, -1)
        after = r.start["similarity"][base]  # learning update 0: the fitted via-points
        gain = after - s[:, 0]
        se = float(np.std(gain, ddof=1) / math.sqrt(gain.size))
        out["baseline_fit_similarity_gain"] = (float(gain.mean()), se, bool(gain.mean() > 2 * se))
    ctrl = control_differences(doc)
    if ctrl:
        out["controls_e_l_moved"] = (sum(c["control_e_l_moved"] for c in ctrl), None,
                                     all(c["control_e_l_moved"] for c in ctrl))
    return out


def baseline_before_learning(doc: dict) -> dict | None:
    """The baseline as the paper means it: the fitted walk before learning (learning update 0 of
    the baseline's runs) beside the stock walk (update 0 of the other runs), and the baseline's
    falls at matched distance. Returns None without a baseline.

    Matched distance: falls per perturbed trial during learning is fitted as a line in the
    end-of-learning D over the proposed method's runs (least squares); the baseline's residuals
    from that line (falls beyond what its distance predicts) are tested against 0 (two-sided
    one-sample t). So "imitation stabilises" is told apart from "slower walks fall less".
    """
    from scipy import stats

    r = runs_of(doc)
    base = r.rows("baseline")
    if not base.size:
        return None
    stock = np.asarray([i for i in range(len(r.labels)) if r.kind[i] != "baseline"], int)

    def mean_se(x):
        x = _finite(x)
        return (float(x.mean()) if x.size else math.nan,
                float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else math.nan)

    out = {"fitted": {k: mean_se(r.start[f][base]) for k, f in (("distance_m", "distance"),
                                                                ("fall_fraction", "trials_fall_fraction"),
                                                                ("similarity", "similarity")) if f in r.start},
           "stock": {k: mean_se(r.start[f][stock]) for k, f in (("distance_m", "distance"),
                                                               ("fall_fraction", "trials_fall_fraction"),
                                                               ("similarity", "similarity")) if f in r.start}}
    proposed = np.asarray([i for i in range(len(r.labels)) if r.kind[i] == "proposed"], int)
    D, f = r.end.get("distance"), r.falls_per_trial
    ok = proposed[np.isfinite(D[proposed]) & np.isfinite(f[proposed])] if D is not None else proposed[:0]
    if ok.size >= 3 and np.ptp(D[ok]) > 0:
        slope, intercept = np.polyfit(D[ok], f[ok], 1)
        resid = f[base] - (intercept + slope * D[base])
        m, se = mean_se(resid)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            p = (float(stats.ttest_1samp(_finite(resid), 0.0).pvalue)
                 if _finite(resid).size > 1 and np.std(_finite(resid)) > 0 else math.nan)
        out["matched"] = {"slope_per_m": float(slope), "intercept": float(intercept),
                          "residual": (m, se), "p": p}
    return out
