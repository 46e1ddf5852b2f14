"""The report's analysis of a run: its groups, their end-of-learning and start statistics.

:func:`analyse` reads metrics.json (through :mod:`mjx_imitation.rundir`) into an
:class:`Analysis`: one :class:`Group` per w_S, control and baseline, with the final trial's and
update 0's fields per run, and the falls during learning; the final trial's readings of the
paper's claims (:mod:`mjx_imitation.report.readings`). No drawing, no simulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjx_imitation import rundir
from mjx_imitation.report.readings import Claim, readings
from mjx_imitation.report.stats import _mean_std
from mjx_imitation.rundir.results import best_runs, curve, robust_e_m
from mjx_imitation.rundir.results import final as _final
from mjx_imitation.rundir.results import num_policies as _num_policies
from mjx_imitation.rundir.results import rows as _rows

_TOL = 1e-6  # w_S are stored as float32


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
class Analysis:
    """What report.md says: the groups, the verdicts, notes on missing data, and (filled by
    write_report from what the run stored: :func:`stored_robustness`, evaluation.json) the
    robustness of each group's best walk and the reachable S_m."""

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
    a.claims = readings(a)
    return a


def stored_robustness(a: Analysis, stored: dict | None) -> dict:
    """The robustness of each group's best final walk, from a stored replay (metrics.json's
    ``robustness``, written by training, or ``mjx-imitation evaluate``'s): {"rows": [{group, run,
    seed, distance_m, e_m, fall_fraction, points, fall_fraction_se, set_distance_m,
    set_distance_se_m, set_e_m}], "stock": fraction, "points": conditions}, or {"message": why there is none}.
    The best run is the one ``export`` picks (run_results.best_runs over this replay)."""
    if not a.finished:
        return {"message": "not computed: the run has no final trial yet"}
    if not stored:
        return {"message": "not stored in the run: training stores it (evaluate_robustness: true), "
                           f"or run `mjx-imitation evaluate {a.path.parent}`"}
    per = stored["per_run"]
    best = best_runs(a.doc, stored)
    set_e_m = robust_e_m(a.doc, stored)
    rows = []
    for g in a.groups:
        r = best[g.label]
        rows.append({"group": g.label, "run": r, "seed": int(a.doc["runs"][r]["seed"]),
                     "distance_m": float(_final(a.doc, "distance")[r]), "e_m": float(_final(a.doc, "e_m")[r]),
                     "fall_fraction": per["fall_fraction"][r], "points": stored["conditions"],
                     "fall_fraction_se": per["fall_fraction_se"][r],
                     "set_distance_m": per["distance_mean_m"][r], "set_distance_se_m": per["distance_se_m"][r],
                     "set_e_m": None if set_e_m is None else float(set_e_m[r])})
    return {"stock": stored["stock"]["fall_fraction"], "points": stored["conditions"], "rows": rows}
