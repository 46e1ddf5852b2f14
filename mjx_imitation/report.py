"""The learning report of a training run: the paper's Figs. 11-14 and report.md with verdicts.

``write_report(run_dir)`` reads ``DIR/metrics.json`` (written by :mod:`mjx_imitation.train`), draws

- ``fig11_distance.png``   walking distance D during learning (paper Fig. 11),
- ``fig12_falls.png``      cumulative falls during learning, (a) with and (b) without the
  conventional baseline (paper Fig. 12),
- ``fig13_em.png``         E_M = D - P_M during learning (paper Fig. 13),
- ``fig14_similarity.png`` similarity S_m during learning (paper Fig. 14),

each the mean over the runs of a group (one curve per w_S, coloured along a colour map, and the
baseline in black, dashed), with a light band of +-1 standard deviation over the runs, and writes
``DIR/report.md``: for each claim of the paper's section 5.2 whether *this* run supports it, with
the numbers, a table per group, the demonstration, the config, the baseline's fit and the timing.

What is plotted and compared: distance, E_M and S are those of the *current* via-points at each
update (their own, unperturbed trial), not the means over the M perturbed trials; falls are the
running total of the M perturbed trials that fell during learning (``cumulative_falls``), which is
what the paper's Fig. 12 counts. "End of learning" values are means over the last ~10 % of the
completed updates (at least one update) of each run; cumulative falls are the final totals.

No JAX here: the report can be drawn from a copied run directory on any machine with numpy and
matplotlib (imported inside the drawing functions, Agg canvas, no pyplot state).
"""

from __future__ import annotations

import itertools
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjx_imitation.errors import ConfigError

__all__ = ["Claim", "Group", "Analysis", "FIGURES", "load_metrics", "analyse", "draw_figures",
           "render_markdown", "write_report", "spearman"]

FIGURES = {
    "distance": "fig11_distance.png",
    "falls": "fig12_falls.png",
    "e_m": "fig13_em.png",
    "similarity": "fig14_similarity.png",
}
REQUIRED_FIELDS = ("distance", "similarity", "e_m", "cumulative_falls")
TAIL_FRACTION = 0.1          # "end of learning" = the last 10 % of the completed updates
SPEARMAN_SUPPORT = -0.7      # claim 2 is supported at a rank correlation this negative or more
FAR_MORE_RATIO = 2.0         # claim 3: "far more often" = at least twice as many falls
_TOL = 1e-9

SUPPORTED, NOT_SUPPORTED = "supported", "not supported"


def _inconclusive(why: str) -> str:
    return f"inconclusive ({why})"


# ---------------------------------------------------------------------------------------------
# reading metrics.json


def _metrics_path(run_dir) -> Path:
    p = Path(run_dir)
    return p if p.name == "metrics.json" and not p.is_dir() else p / "metrics.json"


def load_metrics(run_dir) -> dict:
    """The parsed and checked ``metrics.json`` of a run directory (or the file's own path).

    Raises:
      ConfigError: the file is missing, not JSON, or lacks what the report needs; the message
        starts with the file's path.
    """
    path = _metrics_path(run_dir)
    if not path.exists():
        where = path.parent
        if not where.exists():
            raise ConfigError(f"{path}: no such file (the run directory {where} does not exist)")
        raise ConfigError(f"{path}: no such file (not a training run directory, or the run has "
                          "not written its metrics yet: `mjx-imitation train CONFIG --out DIR`)")
    try:
        raw = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"{path}: not readable as JSON ({e})") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a JSON object, got {type(raw).__name__}")
    for key in ("runs", "per_run", "completed_updates", "num_updates"):
        if key not in raw:
            raise ConfigError(f"{path}: missing key {key!r}")
    runs = raw["runs"]
    if not isinstance(runs, list) or not all(isinstance(r, dict) and "group" in r for r in runs):
        raise ConfigError(f"{path}: 'runs' must be a list of objects with a 'group'")
    for key in ("completed_updates", "num_updates"):
        if not isinstance(raw[key], int) or isinstance(raw[key], bool) or raw[key] < 0:
            raise ConfigError(f"{path}: {key!r} must be a non-negative integer, got {raw[key]!r}")
    per_run = raw["per_run"]
    if not isinstance(per_run, dict):
        raise ConfigError(f"{path}: 'per_run' must be an object of fields")
    for f in REQUIRED_FIELDS:
        if f not in per_run:
            raise ConfigError(f"{path}: per_run lacks the field {f!r}")
    for f, rows in per_run.items():
        _check_rows(path, f"per_run.{f}", rows, len(runs))
    fit = raw.get("baseline_fit")
    if fit is not None:
        if not isinstance(fit, dict):
            raise ConfigError(f"{path}: 'baseline_fit' must be an object")
        fit_rows = fit.get("runs", [])
        if not isinstance(fit_rows, list) or not all(isinstance(i, int) and 0 <= i < len(runs)
                                                     for i in fit_rows):
            raise ConfigError(f"{path}: baseline_fit.runs must list run indices")
        for f, rows in (fit.get("per_run") or {}).items():
            _check_rows(path, f"baseline_fit.per_run.{f}", rows, len(fit_rows))
    return raw


def _check_rows(path, name, rows, n_runs) -> None:
    if not isinstance(rows, list) or len(rows) != n_runs:
        got = len(rows) if isinstance(rows, list) else type(rows).__name__
        raise ConfigError(f"{path}: {name} must hold one list per run ({n_runs}), got {got}")
    for i, row in enumerate(rows):
        if not isinstance(row, list) or not all(_is_number_or_null(v) for v in row):
            raise ConfigError(f"{path}: {name}[{i}] must be a list of numbers or null")


def _is_number_or_null(v) -> bool:
    return v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))


def _array(rows, length: int) -> np.ndarray:
    """[runs, length] float array; null -> NaN, short rows padded with NaN, long ones cut."""
    out = np.full((len(rows), length), np.nan)
    for i, row in enumerate(rows):
        vals = np.array([np.nan if v is None else float(v) for v in row[:length]], float)
        out[i, : len(vals)] = vals
    return out


# ---------------------------------------------------------------------------------------------
# statistics (numpy only)


def _rankdata(x) -> np.ndarray:
    """Ranks 1..n, ties sharing their mean rank."""
    x = np.asarray(x, float)
    order = np.argsort(x, kind="mergesort")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(1, len(x) + 1)
    _, inv = np.unique(x, return_inverse=True)
    return (np.bincount(inv, ranks) / np.bincount(inv))[inv]


def spearman(x, y) -> float:
    """Spearman's rank correlation of two equal-length samples (NaN when either is constant)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) != len(y) or len(x) < 2:
        return math.nan
    rx, ry = _rankdata(x), _rankdata(y)
    if np.ptp(rx) == 0 or np.ptp(ry) == 0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


def _spearman_p_lower(x, y, rho: float, n_random: int = 20000) -> float:
    """One-sided permutation p-value P(rho' <= rho) under random pairing (exact for n <= 8)."""
    if not math.isfinite(rho):
        return math.nan
    rx, ry = _rankdata(x), _rankdata(y)
    n = len(rx)
    if n <= 8:
        perms = np.array(list(itertools.permutations(range(n))))
    else:
        perms = np.argsort(np.random.default_rng(0).random((n_random, n)), axis=1)
    a = rx - rx.mean()
    b = ry[perms] - ry.mean()
    r = (b @ a) / (np.sqrt((a * a).sum()) * np.sqrt((b * b).sum(axis=1)))
    hits = int(np.sum(r <= rho + 1e-12))
    # exact: the identity pairing is among the permutations; random: the usual (k + 1) / (N + 1)
    return hits / len(perms) if n <= 8 else (hits + 1) / (len(perms) + 1)


def _nanmean(a, axis=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(a, axis=axis)


def _mean_std(values) -> tuple[float, float, int]:
    """(mean, sample std (ddof 1; NaN for one value), count) over the finite values."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, 0
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else math.nan, int(v.size)


def _last_finite(row: np.ndarray) -> float:
    fin = np.flatnonzero(np.isfinite(row))
    return float(row[fin[-1]]) if fin.size else math.nan


def _first_finite(row: np.ndarray) -> float:
    fin = np.flatnonzero(np.isfinite(row))
    return float(row[fin[0]]) if fin.size else math.nan


# ---------------------------------------------------------------------------------------------
# analysis


@dataclass
class Group:
    """One curve of the figures: a w_S of the proposed method, or the conventional baseline."""

    label: str
    w_s: float
    baseline: bool
    rows: list[int]
    # per run: end-of-learning values (mean over the tail window) and final cumulative falls
    distance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    e_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    similarity: np.ndarray = field(default_factory=lambda: np.zeros(0))
    falls: np.ndarray = field(default_factory=lambda: np.zeros(0))
    first_distance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    first_similarity: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def stat(self, name: str) -> tuple[float, float, int]:
        return _mean_std(getattr(self, name))

    def mean(self, name: str) -> float:
        return self.stat(name)[0]


@dataclass
class Claim:
    """One statement of the paper's section 5.2 and what this run says about it."""

    number: int
    statement: str
    verdict: str            # "supported", "not supported" or "inconclusive (why)"
    evidence: list[str]     # lines of markdown with the numbers


@dataclass
class Analysis:
    path: Path
    raw: dict
    updates: int            # learning updates analysed (= completed)
    num_updates: int
    tail: int               # updates in the end-of-learning window
    groups: list[Group]
    series: dict            # field -> [runs, updates] array
    claims: list[Claim]
    notes: list[str]        # partial run, missing groups, NaNs ...

    @property
    def proposed(self) -> list[Group]:
        return [g for g in self.groups if not g.baseline]

    @property
    def baseline(self) -> Group | None:
        return next((g for g in self.groups if g.baseline), None)

    def group(self, label: str) -> Group | None:
        return next((g for g in self.groups if g.label == label), None)


def _groups_of(raw: dict) -> list[Group]:
    rows: dict[str, list[int]] = {}
    meta: dict[str, tuple[float, bool]] = {}
    for i, r in enumerate(raw["runs"]):
        lab = str(r["group"])
        idx = r.get("index", i)
        ok = isinstance(idx, int) and not isinstance(idx, bool) and 0 <= idx < len(raw["runs"])
        rows.setdefault(lab, []).append(idx if ok else i)
        w = r.get("w_s")
        meta.setdefault(lab, (math.nan if w is None else float(w), bool(r.get("baseline", False))))
    order = [g for g in (raw.get("groups") or []) if g in rows]
    order += [g for g in rows if g not in order]
    return [Group(lab, meta[lab][0], meta[lab][1], rows[lab]) for lab in order]


def analyse(run_dir_or_metrics) -> Analysis:
    """Group statistics and the verdicts on the paper's claims (no drawing).

    Args:
      run_dir_or_metrics: a run directory, a metrics.json path, or an already loaded dict.
    """
    if isinstance(run_dir_or_metrics, dict):
        raw, path = run_dir_or_metrics, Path("metrics.json")
    else:
        path = _metrics_path(run_dir_or_metrics)
        raw = load_metrics(path)
    done, total = int(raw["completed_updates"]), int(raw["num_updates"])
    lengths = [len(row) for rows in raw["per_run"].values() for row in rows] or [0]
    U = min(done, max(lengths))
    notes: list[str] = []
    if done < total:
        notes.append(f"**Partial run:** {done} of {total} learning updates completed; every number "
                     "and verdict below is on the updates completed so far.")
    fit = raw.get("baseline_fit") or {}
    if fit and fit.get("completed_updates", 0) < fit.get("num_updates", 0):
        notes.append(f"**Baseline fit incomplete:** {fit.get('completed_updates')} of "
                     f"{fit.get('num_updates')} fit updates completed.")
    if U < done:
        notes.append(f"metrics.json holds only {U} of the {done} completed updates per run; "
                     f"the report uses those {U}.")
    series = {f: _array(rows, U) for f, rows in raw["per_run"].items()}
    tail = max(1, math.ceil(TAIL_FRACTION * U)) if U else 0
    groups = _groups_of(raw)
    for g in groups:
        idx = np.asarray(g.rows, int)
        if U:
            win = slice(U - tail, U)
            g.distance = _nanmean(series["distance"][idx, win], axis=1)
            g.e_m = _nanmean(series["e_m"][idx, win], axis=1)
            g.similarity = _nanmean(series["similarity"][idx, win], axis=1)
            g.falls = np.array([_last_finite(r) for r in series["cumulative_falls"][idx]])
            g.first_distance = np.array([_first_finite(r) for r in series["distance"][idx]])
            g.first_similarity = np.array([_first_finite(r) for r in series["similarity"][idx]])
        else:
            for name in ("distance", "e_m", "similarity", "falls", "first_distance",
                         "first_similarity"):
                setattr(g, name, np.full(len(idx), np.nan))
    for f in REQUIRED_FIELDS:
        n_nan = int(np.sum(~np.isfinite(series[f])))
        if n_nan:
            notes.append(f"`{f}` has {n_nan} missing or non-finite value(s) (null in "
                         "metrics.json); they are left out of the means.")
    if not any(g.baseline for g in groups):
        notes.append("No conventional baseline in this run (`sweep.baseline: false`).")
    a = Analysis(path, raw, U, total, tail, groups, series, [], notes)
    a.claims = [_claim_distance(a), _claim_falls_trend(a), _claim_baseline_falls(a),
                _claim_similarity(a), _claim_baseline_distance(a), _claim_full_imitation(a)]
    return a


def _ws_label(g: Group) -> str:
    return "baseline" if g.baseline else f"w_S = {g.w_s:g}"


def _f(x: float, digits: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _window_text(a: Analysis) -> str:
    if a.tail == 0:
        return "no completed update"
    if a.tail == 1:
        return f"the last completed update (update {a.updates - 1})"
    return f"the mean over the last {a.tail} updates ({a.updates - a.tail}-{a.updates - 1})"


def _claim_distance(a: Analysis) -> Claim:
    st = "Learning with 0 < w_S < 1 walks farther than with w_S = 0 or w_S = 1 (Fig. 11)."
    prop = [g for g in a.proposed if math.isfinite(g.mean("distance"))]
    ev = [f"Distance D of the current via-points, {_window_text(a)}, mean over runs:"]
    ev += [f"- {_ws_label(g)}: {_f(g.mean('distance'))} m" for g in prop]
    if a.updates < 2:
        return Claim(1, st, _inconclusive(f"only {a.updates} learning update(s) completed"), ev)
    lo = next((g for g in prop if abs(g.w_s) < _TOL), None)
    hi = next((g for g in prop if abs(g.w_s - 1) < _TOL), None)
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
    ev += [f"Interior weights: mean {_f(d_mean)} m, best {_f(d_best)} m ({_ws_label(best)}); "
           f"endpoints: w_S = 0 {_f(d_lo)} m, w_S = 1 {_f(d_hi)} m. "
           f"{len(beat)} of {len(inner)} interior weights walk farther than both endpoints."]
    spread = [s for g in (lo, hi, *inner) if math.isfinite(s := g.stat("distance")[1])]
    margin = d_mean - max(d_lo, d_hi)
    if spread and margin > 0 and margin < float(np.mean(spread)):
        ev.append(f"Caution: the margin ({_f(margin)} m) is smaller than the typical run-to-run "
                  f"standard deviation ({_f(float(np.mean(spread)))} m).")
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
    prop = [g for g in a.proposed if math.isfinite(g.mean("falls"))]
    ev = ["Cumulative falls at the end of learning (final totals), mean over runs:"]
    ev += [f"- {_ws_label(g)}: {_f(g.mean('falls'), 1)}" for g in prop]
    if a.updates < 1:
        return Claim(2, st, _inconclusive("no learning update completed"), ev)
    if len(prop) < 3:
        return Claim(2, st, _inconclusive(f"only {len(prop)} w_S group(s) with finite falls; a "
                                          "trend needs at least 3"), ev)
    w = np.array([g.w_s for g in prop])
    falls = np.array([g.mean("falls") for g in prop])
    rho = spearman(w, falls)
    run_w = np.concatenate([np.full(len(g.falls), g.w_s) for g in prop])
    run_f = np.concatenate([g.falls for g in prop])
    fin = np.isfinite(run_f)
    rho_runs = spearman(run_w[fin], run_f[fin])
    if not math.isfinite(rho):
        why = "no learning run fell" if np.all(falls == 0) else "equal falls for every w_S"
        return Claim(2, st, _inconclusive(why + ": the rank correlation is undefined"), ev)
    p = _spearman_p_lower(w, falls, rho)
    ev.append(f"Spearman rank correlation between w_S and the mean final cumulative falls: "
              f"rho = {rho:+.3f} over {len(prop)} weights (one-sided permutation p = {p:.2g}); "
              f"over the {int(fin.sum())} single runs: rho = {_f(rho_runs)}.")
    if rho <= SPEARMAN_SUPPORT:
        verdict = SUPPORTED
    elif rho >= 0:
        verdict = NOT_SUPPORTED
    else:
        verdict = _inconclusive(f"the rank correlation is negative but weak: rho = {rho:+.3f}, "
                                f"above {SPEARMAN_SUPPORT}")
    return Claim(2, st, verdict, ev)


def _claim_baseline_falls(a: Analysis) -> Claim:
    st = ("The conventional baseline (fitted to the demonstration, then learned with w_S = 0) "
          "falls far more often during learning than the proposed method (Fig. 12(a)).")
    prop = [g for g in a.proposed if math.isfinite(g.mean("falls"))]
    base = a.baseline
    ev = []
    if base is None or not math.isfinite(base.mean("falls")):
        return Claim(3, st, _inconclusive("no baseline group in this run" if base is None
                                          else "the baseline has no finite falls"), ev)
    if not prop:
        return Claim(3, st, _inconclusive("no proposed-method group with finite falls"), ev)
    if a.updates < 1:
        return Claim(3, st, _inconclusive("no learning update completed"), ev)
    fb = base.mean("falls")
    fp = float(np.mean([g.mean("falls") for g in prop]))
    ratio = fb / fp if fp > 0 else (math.inf if fb > 0 else math.nan)
    ev.append(f"Final cumulative falls: baseline {_f(fb, 1)} (mean over {base.stat('falls')[2]} "
              f"runs), proposed method {_f(fp, 1)} (mean over the {len(prop)} w_S groups); "
              f"ratio baseline / proposed = {_f(ratio, 2) if math.isfinite(ratio) else ratio}.")
    zero = next((g for g in prop if abs(g.w_s) < _TOL), None)
    if zero is not None and zero.mean("falls") > 0:
        ev.append(f"Against w_S = 0 alone (the same objective from the stock via-points): "
                  f"{_f(zero.mean('falls'), 1)} falls, ratio {_f(fb / zero.mean('falls'), 2)}.")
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
    groups = [g for g in a.groups
              if math.isfinite(g.mean("first_similarity")) and math.isfinite(g.mean("similarity"))]
    ev = [f"S of the current via-points at the first learning update vs {_window_text(a)}, mean "
          "over runs:"]
    for g in groups:
        s0, s1 = g.mean("first_similarity"), g.mean("similarity")
        ev.append(f"- {_ws_label(g)}: {_f(s0)} -> {_f(s1)} (change {s1 - s0:+.4f})")
    if a.updates < 2:
        return Claim(4, st, _inconclusive(f"only {a.updates} learning update(s) completed"), ev)
    one = next((g for g in groups if not g.baseline and abs(g.w_s - 1) < _TOL), None)
    others = [g for g in groups if g is not one]
    if not others:
        return Claim(4, st, _inconclusive("no group other than w_S = 1"), ev)
    dec = [g for g in others if g.mean("similarity") < g.mean("first_similarity")]
    not_dec = [g for g in others if g not in dec]
    exceptions = f" (not for: {', '.join(_ws_label(g) for g in not_dec)})" if not_dec else ""
    ev.append(f"S decreased for {len(dec)} of the {len(others)} curves other than w_S = 1"
              f"{exceptions}.")
    if one is None:
        return Claim(4, st, _inconclusive("no w_S = 1 group to test the exception"), ev)
    one_dec = one.mean("similarity") < one.mean("first_similarity")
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
    if base is None or not math.isfinite(base.mean("distance")):
        return Claim(5, st, _inconclusive("no baseline group with finite distances"), [])
    if not prop or a.updates < 1:
        return Claim(5, st, _inconclusive("no proposed-method group with finite distances"), [])
    best = max(prop, key=lambda g: g.mean("distance"))
    db, dp = base.mean("distance"), best.mean("distance")
    ev = [f"Distance, {_window_text(a)}: baseline {_f(db)} m; best proposed {_f(dp)} m "
          f"({_ws_label(best)})."]
    return Claim(5, st, SUPPORTED if db > dp else NOT_SUPPORTED, ev)


def _claim_full_imitation(a: Analysis) -> Claim:
    st = ("w_S = 1 walks shorter than the other weights, yet farther than at the beginning of "
          "learning (Fig. 11).")
    prop = [g for g in a.proposed if math.isfinite(g.mean("distance"))]
    one = next((g for g in prop if abs(g.w_s - 1) < _TOL), None)
    if one is None:
        return Claim(6, st, _inconclusive("no w_S = 1 group with finite distances"), [])
    if a.updates < 2:
        return Claim(6, st, _inconclusive(f"only {a.updates} learning update(s) completed"), [])
    rest = [g for g in prop if g is not one]
    d1, d0 = one.mean("distance"), one.mean("first_distance")
    ev = [f"w_S = 1: {_f(d0)} m at the first update, {_f(d1)} m at the end ({_window_text(a)})."]
    if not rest:
        return Claim(6, st, _inconclusive("no other w_S group to compare with"), ev)
    d_min_other = min(g.mean("distance") for g in rest)
    ev.append(f"Shortest distance among the other weights: {_f(d_min_other)} m.")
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
# figures


def _colour(g: Group, proposed_ws):
    from matplotlib import colormaps

    if g.baseline:
        return "black"
    lo, hi = min(proposed_ws), max(proposed_ws)
    t = 0.5 if hi - lo < _TOL else (g.w_s - lo) / (hi - lo)
    return colormaps["viridis"](0.05 + 0.85 * t)


def _draw_curves(ax, a: Analysis, fld: str, groups: list[Group], ylabel: str,
                 floor: float | None = None) -> None:
    from matplotlib.ticker import MaxNLocator

    x = np.arange(a.updates)
    ws = [g.w_s for g in a.proposed if math.isfinite(g.w_s)] or [0.0]
    if a.updates == 0:
        ax.text(0.5, 0.5, "no learning update completed yet", ha="center", va="center",
                transform=ax.transAxes)
    for g in groups:
        y = a.series[fld][np.asarray(g.rows, int)]
        m = _nanmean(y, axis=0)
        col = _colour(g, ws)
        style = (dict(color=col, lw=2.2, ls="--", zorder=5) if g.baseline
                 else dict(color=col, lw=1.5))
        ax.plot(x, m, label=g.label, marker="o" if a.updates <= 3 else None, ms=3, **style)
        if len(g.rows) > 1:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                s = np.nanstd(y, axis=0, ddof=1)
            lo = m - s if floor is None else np.maximum(m - s, floor)
            ax.fill_between(x, lo, m + s, color=col, alpha=0.10, lw=0)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("update")
    ax.set_ylabel(ylabel)
    if a.updates:
        ax.set_xlim(0, max(a.updates - 1, 1))
    ax.grid(alpha=0.3)
    if groups:
        ax.legend(fontsize=7, ncol=2 if len(groups) > 6 else 1, loc="best", framealpha=0.8)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _figure(a: Analysis, fld: str, title: str, ylabel: str, path: Path) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 4.8))
    ax = fig.subplots()
    _draw_curves(ax, a, fld, a.groups, ylabel)
    ax.set_title(title + "\ncurrent via-points, mean over runs (band: ±1 std over runs)",
                 fontsize=10)
    return _save(fig, path)


def _falls_figure(a: Analysis, path: Path) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 4.8))
    ax_a, ax_b = fig.subplots(1, 2)
    ylabel = "cumulative falls (perturbed trials)"
    _draw_curves(ax_a, a, "cumulative_falls", a.groups, ylabel, floor=0.0)
    ax_a.set_title("(a) with the conventional baseline", fontsize=10)
    _draw_curves(ax_b, a, "cumulative_falls", a.proposed, ylabel, floor=0.0)
    ax_b.set_title("(b) proposed method only", fontsize=10)
    fig.suptitle("Cumulative falls of the M perturbed trials during learning (cf. paper Fig. 12), "
                 "mean over runs (band: ±1 std)", fontsize=11)
    return _save(fig, path)


def draw_figures(a: Analysis, out_dir) -> dict[str, Path]:
    """Write the four PNGs into out_dir; returns {figure key: path}."""
    out = Path(out_dir)
    return {
        "distance": _figure(a, "distance", "Walking distance during learning (cf. paper Fig. 11)",
                            "distance D (m)", out / FIGURES["distance"]),
        "falls": _falls_figure(a, out / FIGURES["falls"]),
        "e_m": _figure(a, "e_m", "E_M = D - P_M during learning (cf. paper Fig. 13)", "E_M",
                       out / FIGURES["e_m"]),
        "similarity": _figure(a, "similarity", "Similarity S_m during learning (cf. paper Fig. 14)",
                              "similarity S_m", out / FIGURES["similarity"]),
    }


# ---------------------------------------------------------------------------------------------
# report.md


def _pm(stat: tuple[float, float, int], digits: int = 3) -> str:
    m, s, n = stat
    if n == 0:
        return "n/a"
    if n == 1 or not math.isfinite(s):
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def _get(d, *keys, default=None):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def _config_lines(a: Analysis) -> list[str]:
    raw, cfg = a.raw, a.raw.get("config") or {}
    trial = raw.get("trial") or {}
    M = _get(cfg, "learning", "num_policies")
    lines = [
        f"- M (perturbed via-point sets per update): {M if M is not None else 'n/a'}",
        f"- learning updates: {a.updates} completed of {a.num_updates}",
        f"- runs: {len(raw['runs'])} in {len(a.groups)} groups; runs per group: "
        + ", ".join(f"{g.label} {len(g.rows)}" for g in a.groups),
        f"- w_S values: {', '.join(f'{g.w_s:g}' for g in a.proposed) or 'none'}; baseline: "
        + ("yes" if a.baseline else "no"),
        f"- trial: {_get(cfg, 'trial', 'walking_steps', default='n/a')} walking steps, "
        f"{_f(trial.get('seconds'), 2) if trial.get('seconds') is not None else 'n/a'} s, "
        f"{trial.get('control_steps', 'n/a')} control steps, {trial.get('physics_steps', 'n/a')} "
        "physics steps",
    ]
    eps, eta = _get(cfg, "learning", "epsilon_deg"), _get(cfg, "learning", "eta_deg")
    if eps is not None:
        lines.append(f"- perturbation epsilon {eps} deg, step eta {eta} deg, step rule "
                     f"{_get(cfg, 'learning', 'step_rule', default='n/a')}; "
                     f"{len(raw.get('parameters') or [])} learned parameters")
    ev = cfg.get("evaluation") if isinstance(cfg, dict) else None
    if ev:
        lines.append("- evaluation: " + ", ".join(f"{k} = {v}" for k, v in ev.items()))
    if "seed" in cfg:
        lines.append(f"- seed: {cfg['seed']}")
    fit = raw.get("baseline_fit") or {}
    if fit:
        lines.append(f"- baseline fit: {fit.get('completed_updates')} of {fit.get('num_updates')} "
                     "updates")
    return lines


def _fit_lines(a: Analysis) -> list[str]:
    fit = a.raw.get("baseline_fit") or {}
    base = a.baseline
    if base is None:
        return ["No baseline in this run."]
    rows = (fit.get("per_run") or {}).get("similarity")
    n = int(fit.get("completed_updates") or 0)
    if not rows or n == 0:
        return ["The baseline's fit has no recorded updates."]
    s = _array(rows, n)
    before = _mean_std([_first_finite(r) for r in s])
    last = _mean_std([_last_finite(r) for r in s])
    lines = [f"The baseline's via-points were fitted to the demonstration (E = S_m, no fall "
             f"penalty) over {n} of {fit.get('num_updates')} updates of M trials each, "
             f"{len(fit.get('runs') or [])} runs.",
             f"- S_m of the stock via-points (fit update 0): {_pm(before, 4)}",
             f"- S_m at the last fit update ({n - 1}): {_pm(last, 4)}"]
    if a.updates:
        after = base.stat("first_similarity")
        lines.append(f"- S_m of the fitted via-points (= learning update 0 of the baseline): "
                     f"{_pm(after, 4)}")
        if math.isfinite(before[0]) and math.isfinite(after[0]):
            d = after[0] - before[0]
            lines.append(f"- change of S_m by the fit: {d:+.4f} ("
                         + ("the fit raised the similarity" if d > 0 else
                            "the fit did not raise the similarity") + ")")
    falls = (fit.get("per_run") or {}).get("cumulative_falls")
    if falls:
        lines.append(f"- perturbed trials fallen during the fit: "
                     f"{_pm(_mean_std([_last_finite(r) for r in _array(falls, n)]), 1)} "
                     "(not counted in the learning-phase falls)")
    return lines


def _demo_lines(raw: dict) -> list[str]:
    d = raw.get("demonstration")
    if not isinstance(d, dict) or not d:
        return ["No demonstration summary in metrics.json."]
    names = {"source": "source", "start_s": "walking segment start (s)",
             "end_s": "walking segment end (s)", "period_s": "period tau_m (s)",
             "phase_frac": "phase alpha_m (fraction of the robot cycle)",
             "robot_period_s": "robot walking period (s)"}
    out = []
    for k, v in d.items():
        val = _f(v) if isinstance(v, float) else (str(v) if v is not None else "n/a")
        out.append(f"- {names.get(k, k)}: {val}")
    return out


def _timing_lines(a: Analysis) -> list[str]:
    t = a.raw.get("timing") or {}
    if not t:
        return ["No timing in metrics.json."]
    firsts = t.get("first_update_of_phase_s") or {}
    mean = t.get("mean_update_s")
    lines = [f"- device: {t.get('device', 'n/a')}"]
    for phase, seconds in firsts.items():
        lines.append(f"- first {phase} update (includes compiling): {_f(seconds, 2)} s")
    lines.append(f"- mean later update: {_f(mean, 3)} s")
    fit = a.raw.get("baseline_fit") or {}
    steps = a.updates + int(fit.get("completed_updates") or 0)
    if firsts and mean is not None and steps >= len(firsts):
        total = sum(firsts.values()) + mean * (steps - len(firsts))
        lines.append(f"- about {total:.1f} s for the {steps} updates done (fit and learning)")
    return lines


def _table(a: Analysis) -> list[str]:
    head = ["| group | runs | distance D (m) | cumulative falls | E_M | S_m |",
            "|---|---|---|---|---|---|"]
    return head + [
        f"| {g.label} | {len(g.rows)} | {_pm(g.stat('distance'))} | {_pm(g.stat('falls'), 1)} | "
        f"{_pm(g.stat('e_m'))} | {_pm(g.stat('similarity'))} |" for g in a.groups]


def _blocks(lines: list[str]) -> list[str]:
    """Evidence lines, blank lines between paragraphs and lists (so markdown keeps them apart)."""
    out: list[str] = []
    for line in lines:
        if out and line.startswith("- ") != out[-1].startswith("- "):
            out.append("")
        elif out and not line.startswith("- "):
            out.append("")
        out.append(line)
    return out + ([""] if out else [])


def render_markdown(a: Analysis) -> str:
    """report.md's text for an analysis (figures are linked by their file names)."""
    cfg_name = _get(a.raw, "config", "motion", default=None)
    L = [f"# Imitation-learning report: {a.path.parent.name or a.path.parent}", ""]
    L += [f"Run directory `{a.path.parent}`" + (f", motion `{cfg_name}`" if cfg_name else "")
          + f"; {a.updates} of {a.num_updates} learning updates.", ""]
    if a.notes:
        L += [f"> {n}" for n in a.notes] + [""]
    L += ["What is measured: distance D, E_M and S_m are those of the **current via-points** at "
          "each update (their own unperturbed trial), not the means over the M perturbed trials. "
          "Falls are the running total of perturbed trials that fell during learning "
          "(`cumulative_falls`, the paper's 'incremental times of falling'). "
          + (f"End-of-learning values are {_window_text(a)} of each run; falls are the final "
             "totals. " if a.updates else "")
          + "Group values are mean ± sample standard deviation over the runs (no ± with one "
          "run).",
          ""]
    L += ["## Claims of the paper's section 5.2", "",
          "Verdicts are what this simulation shows, not what the paper reports.", "",
          "| # | claim | verdict |", "|---|---|---|"]
    L += [f"| {c.number} | {c.statement} | {c.verdict} |" for c in a.claims]
    L += [""]
    for c in a.claims:
        L += [f"### Claim {c.number}: {c.statement}", "", f"**Verdict: {c.verdict}.**", ""]
        L += _blocks(c.evidence)
    L += ["## Groups at the end of learning", ""]
    L += _table(a) + [""]
    L += ["## Figures", "",
          "Mean over the runs of each group (band: ±1 standard deviation over runs), one curve "
          "per w_S (colour map, dark = small w_S) and the conventional baseline (black, dashed); "
          "x axis: learning update. Distance, E_M and S_m are of the current via-points.", "",
          "- Fig. 11, walking distance: "
          f"![walking distance during learning]({FIGURES['distance']})",
          f"- Fig. 12, cumulative falls, (a) with and (b) without the baseline: "
          f"![cumulative falls during learning]({FIGURES['falls']})",
          f"- Fig. 13, E_M: ![E_M during learning]({FIGURES['e_m']})",
          f"- Fig. 14, similarity: ![similarity during learning]({FIGURES['similarity']})", ""]
    L += ["## Demonstration", ""] + _demo_lines(a.raw) + [""]
    L += ["## Configuration", ""] + _config_lines(a) + [""]
    L += ["## The baseline's fit to the demonstration", ""] + _fit_lines(a) + [""]
    L += ["## Timing", ""] + _timing_lines(a) + [""]
    return "\n".join(L)


def write_report(run_dir) -> Path:
    """Draw Figs. 11-14 into run_dir and write run_dir/report.md; returns report.md's path.

    Raises:
      ConfigError: run_dir/metrics.json is missing or malformed (the message names the file).
    """
    out = Path(run_dir)
    if out.name == "metrics.json" and not out.is_dir():
        out = out.parent
    a = analyse(out / "metrics.json")
    draw_figures(a, out)
    path = out / "report.md"
    tmp = out / "report.md.tmp"
    tmp.write_text(render_markdown(a))
    tmp.replace(path)
    return path
