"""What a run's metrics.json says, as arrays: its learning curves and the best run of each group.

The one reading of a metrics.json document (:func:`mjx_imitation.rundir.read_metrics`) that the
report, export, the viewer and render share: :func:`curve` (one quantity of every run over the
learning updates, the final trial at u = U), :func:`best_runs` (the run ``export`` picks by
default in each group: the highest E_M of the final walk over the robustness set among the
walks whose final trial did not fall, or the highest final E_M when the run holds no replay)
and :data:`CURVES`, the paper's Figs. 11-14.
Pure: numpy on a document; nothing is read or simulated here.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjx_imitation.rundir.metrics import trial_fields

__all__ = ["Curve", "CURVES", "rows", "final", "num_policies", "curve", "robust_e_m", "best_of", "best_runs"]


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


def rows(doc: dict, name: str, fit: bool = False) -> np.ndarray:
    """per_run[name] (or baseline_fit.per_run[name]) as a float array [runs, updates], null -> NaN."""
    rows = (doc.get("baseline_fit") or {}).get("per_run", {}).get(name, []) if fit else doc["per_run"][name]
    n = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), n), np.nan)
    for i, row in enumerate(rows):
        out[i, : len(row)] = [np.nan if v is None else float(v) for v in row]
    return out


def final(doc: dict, name: str) -> np.ndarray:
    """final.per_run[name] as [R] floats (NaN everywhere while the run has no final trial)."""
    R = len(doc["runs"])
    if doc.get("final") is None:
        return np.full(R, np.nan)
    return np.array([np.nan if v is None else float(v) for v in doc["final"]["per_run"][name]])


def num_policies(doc: dict) -> int:
    return int(doc["config"]["learning"]["num_policies"])


def curve(doc: dict, key: str) -> tuple[np.ndarray, np.ndarray]:
    """One learning curve of every run: (x [n], learning updates u; values [R, n]).

    ``distance``, ``e_m``, ``similarity`` (and any other trial field): the trial of update u's
    via-points for u < completed_updates, then the final trial at u = U once the run has one.
    ``falls_per_trial``: the perturbed trials of updates 0 .. u that fell, per trial
    (cumulative_falls / ((u + 1) M)), at u = 0 .. completed_updates - 1.
    """
    if key == "falls_per_trial":
        cum = rows(doc, "cumulative_falls")
        x = np.arange(cum.shape[1])
        return x, cum / ((x + 1) * num_policies(doc))
    if key not in trial_fields():
        raise KeyError(f"no learning curve {key!r}")
    values = rows(doc, key)
    x = np.arange(values.shape[1])
    if doc.get("final") is not None:
        values = np.concatenate([values, final(doc, key)[:, None]], axis=1)
        x = np.append(x, int(doc["final"]["update"]))
    return x, values


def robust_e_m(doc: dict, replay: dict | None = None) -> np.ndarray | None:
    """[R] each final walk's E_M (Eq. 12) averaged over the robustness set, m: the mean distance
    over its conditions minus P_M times its fall fraction (E_M is linear in both). ``replay``: the
    stored replay of the final walks (default metrics.json's ``robustness``; ``mjx-imitation
    evaluate`` stores it in evaluation.json instead). None when there is none or it does not
    cover every run.

    Why the best walk is chosen by it: a walk for a robot must do well over the conditions the
    robot may meet, and one nominal trial of a walk near a fall can turn on the last bits of its
    angles (the farthest single trial is often the most fragile walk).
    """
    rob = (replay if replay is not None else doc.get("robustness")) or {}
    per_run = rob.get("per_run") or {}
    mean, fell = per_run.get("distance_mean_m"), per_run.get("fall_fraction")
    if mean is None or fell is None or len(mean) != len(doc["runs"]) or len(fell) != len(mean):
        return None
    penalty = float(doc["config"]["evaluation"]["fall_penalty_m"])
    nan = lambda v: [np.nan if x is None else float(x) for x in v]
    return np.asarray(nan(mean), np.float64) - penalty * np.asarray(nan(fell), np.float64)


def best_of(e_m, candidates: list[int], eligible=None) -> int:
    """The run of ``candidates`` (indices into ``e_m``, at least one) with the highest E_M: NaN
    (and any other non-finite value) counts as worst, ties go to the first candidate. With
    ``eligible`` ([R] bools), only the eligible candidates compete, unless none is. The rule of
    :func:`best_runs` and of ``export``'s default run."""
    if eligible is not None:
        candidates = [c for c in candidates if eligible[c]] or list(candidates)
    values = np.asarray(e_m, np.float64)[candidates]
    values = np.where(np.isfinite(values), values, -np.inf)
    return candidates[int(np.argmax(values))]


def best_e_m(doc: dict, replay: dict | None = None) -> tuple[np.ndarray, np.ndarray | None, str]:
    """([R] the E_M the best runs are chosen by, [R] which runs may be chosen or None (all), what
    it is). Once the final walks are replayed: their E_M over the robustness set
    (:func:`robust_e_m`), among the walks whose final trial did not fall (a walk for a robot must
    walk the trial it learned on, and do best over the conditions it may meet); else the final
    trial's E_M; while the run has no final trial, the last measured update's (zeros before any
    update)."""
    over_set = robust_e_m(doc, replay) if doc.get("final") is not None else None
    if over_set is not None:
        return over_set, ~(final(doc, "fell") > 0.5), "E_M over the robustness set"
    if doc.get("final") is not None:
        return final(doc, "e_m"), None, "final E_M"
    measured = rows(doc, "e_m")
    if measured.shape[1]:
        return measured[:, -1], None, "E_M of the last update"
    return np.zeros(len(doc["runs"])), None, "no E_M yet"


def best_runs(doc: dict, replay: dict | None = None) -> dict[str, int]:
    """The best run of each group, as ``export`` chooses (:func:`best_of` of :func:`best_e_m`:
    NaN counts as worst, ties go to the first run)."""
    e_m, eligible, _ = best_e_m(doc, replay)
    out = {}
    for g in doc["groups"]:
        idx = [i for i, r in enumerate(doc["runs"]) if r["group"] == g]
        if idx:
            out[g] = best_of(e_m, idx, eligible)
    return out
