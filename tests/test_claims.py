"""The declared analysis: one verdict rule, Holm's correction and the gates, on synthetic
metrics.json documents whose answers are known by construction."""

import math

import numpy as np
import pytest

from mjx_imitation import claims

M, U = 10, 20


def _doc(groups: dict, *, fit_similarity=None, robustness=None):
    """A metrics.json document. groups: label -> dict(w_s, kind, d_end, s_start, s_end, falls,
    trials_fall, e_l_start, e_l_end, d_start); every value a list over the group's runs. The per-run
    curves are constant over the updates except for D and S, which go linearly from start to end
    over the first U - 10 updates and stay at the end value for the last 10."""
    runs, per_run = [], {k: [] for k in ("distance", "similarity", "e_m", "e_l", "fell", "trials_e_l",
                                         "trials_fall_fraction", "cumulative_falls")}
    ramp = np.concatenate([np.linspace(0, 1, U - 10), np.ones(10)])
    for label, g in groups.items():
        n = len(g["d_end"])
        for i in range(n):
            kind = g.get("kind", "proposed")
            runs.append({"index": len(runs), "group": label, "w_s": 0.0 if kind != "proposed" else g["w_s"],
                         "w_d": 1.0, "seed": i, "baseline": kind == "baseline", "control": kind == "control",
                         "control_w_s": g["w_s"] if kind == "control" else 0.0})
            d0 = g.get("d_start", [0.16] * n)[i]
            s0, s1 = g.get("s_start", [0.5] * n)[i], g.get("s_end", [0.5] * n)[i]
            per_run["distance"].append((d0 + (g["d_end"][i] - d0) * ramp).tolist())
            per_run["similarity"].append((s0 + (s1 - s0) * ramp).tolist())
            per_run["e_m"].append((d0 + (g["d_end"][i] - d0) * ramp).tolist())
            el0, el1 = g.get("e_l_start", [0.0] * n)[i], g.get("e_l_end", [0.0] * n)[i]
            per_run["e_l"].append([0.0] * U)
            per_run["trials_e_l"].append((el0 + (el1 - el0) * ramp).tolist())
            per_run["fell"].append([0.0] * U)
            per_run["trials_fall_fraction"].append([g.get("trials_fall", [0.0] * n)[i]] * U)
            total = g.get("falls", [0] * n)[i]
            per_run["cumulative_falls"].append(np.round(np.linspace(total / U, total, U)).tolist())
    doc = {"runs": runs, "per_run": per_run, "completed_updates": U,
           "config": {"learning": {"num_policies": M}}}
    if fit_similarity is not None:
        doc["baseline_fit"] = {"per_run": {"similarity": [[s] * 3 for s in fit_similarity]}}
    if robustness is not None:
        doc["robustness"] = {"conditions": 36, "per_run": {"fall_fraction": robustness}}
    return doc


def _by_number(cs):
    return {c.number: c for c in cs}


SPREAD = [-0.02, -0.01, 0.0, 0.01, 0.02]


def _around(x):
    return [x + d for d in SPREAD]


def test_claim_1_supported_not_supported_inconclusive():
    def verdict(d0, d6, d1):
        doc = _doc({"w_S=0.0": {"w_s": 0.0, "d_end": _around(d0)}, "w_S=0.6": {"w_s": 0.6, "d_end": _around(d6)},
                    "w_S=1.0": {"w_s": 1.0, "d_end": _around(d1)}})
        return _by_number(claims.paper_claims(doc))["1"].verdict

    assert verdict(0.5, 1.0, 0.2) == claims.SUPPORTED
    assert verdict(1.0, 0.5, 0.2) == claims.NOT_SUPPORTED  # w_S = 0 walks farther, significantly
    assert verdict(0.5, 0.51, 0.2) == claims.INCONCLUSIVE  # 0.6 beats 0 by less than the noise


def test_the_declared_weight_decides_not_the_best_of_the_sweep():
    doc = _doc({"w_S=0.0": {"w_s": 0.0, "d_end": _around(0.5)}, "w_S=0.2": {"w_s": 0.2, "d_end": _around(2.0)},
                "w_S=0.6": {"w_s": 0.6, "d_end": _around(0.3)}, "w_S=1.0": {"w_s": 1.0, "d_end": _around(0.2)}})
    c1 = _by_number(claims.paper_claims(doc))["1"]
    assert c1.verdict == claims.NOT_SUPPORTED  # w_S = 0.2 winning by chance or not changes nothing


def test_end_of_learning_is_the_mean_of_the_last_ten_updates():
    doc = _doc({"w_S=0.0": {"w_s": 0.0, "d_end": [0.5, 0.6]}})
    doc["per_run"]["distance"][0][-1] = 99.0  # one wild last trial moves the mean by a tenth of it
    r = claims.runs_of(doc)
    assert r.end["distance"][0] == pytest.approx((0.5 * 9 + 99.0) / 10)
    assert r.end["distance"][1] == pytest.approx(0.6)


def test_falls_need_thirty_pooled_falls():
    base = {"w_S=0.6": {"w_s": 0.6, "d_end": _around(0.5), "falls": [1, 2, 1, 1, 0]},
            "baseline": {"w_s": 0.0, "kind": "baseline", "d_end": _around(0.5), "falls": [4, 5, 4, 4, 3]}}
    c3 = _by_number(claims.paper_claims(_doc(base)))["3"]
    assert c3.verdict == claims.NO_EVIDENCE and "fewer than 30" in c3.why
    more = {k: {**v, "falls": [10 * f for f in v["falls"]]} for k, v in base.items()}
    assert _by_number(claims.paper_claims(_doc(more)))["3"].verdict == claims.SUPPORTED


def test_no_variance_is_no_evidence():
    doc = _doc({"w_S=0.6": {"w_s": 0.6, "d_end": [0.5] * 5, "s_start": [0.5] * 5, "s_end": [0.5] * 5},
                "w_S=1.0": {"w_s": 1.0, "d_end": [0.5] * 5}})
    c4 = _by_number(claims.paper_claims(doc))["4"]
    assert c4.verdict == claims.NO_EVIDENCE and "no run changed" in c4.why


def test_falls_trend_by_rank_correlation():
    groups = {f"w_S={w:.1f}": {"w_s": w, "d_end": _around(0.5), "falls": [int(200 * (1 - w)) + k for k in range(5)]}
              for w in (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)}
    c2 = _by_number(claims.paper_claims(_doc(groups)))["2"]
    assert c2.verdict == claims.SUPPORTED and c2.tests[0].estimate < -0.9
    rising = {k: {**v, "falls": [int(200 * v["w_s"]) + 1 + k2 for k2 in range(5)]} for k, v in groups.items()}
    assert _by_number(claims.paper_claims(_doc(rising)))["2"].verdict == claims.NOT_SUPPORTED


def test_missing_groups_are_no_evidence():
    c = claims.paper_claims(_doc({"w_S=0.0": {"w_s": 0.0, "d_end": _around(0.5)}}))
    assert all(x.verdict == claims.NO_EVIDENCE for x in c)
    assert "no w_S = 0.6 and no w_S = 1 group" in _by_number(c)["1"].why


def test_holm_adjustment_by_hand():
    # p = 0.01, 0.04, 0.03 -> sorted 0.01 x3 = 0.03, 0.03 x2 = 0.06, 0.04 x1 = 0.04 -> max so far 0.06
    np.testing.assert_allclose(claims.holm([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06])
    assert math.isnan(claims.holm([0.2, float("nan")])[1])
    assert claims.holm([0.2, float("nan")])[0] == pytest.approx(0.4)  # a claim without a p still counts


def test_holm_turns_a_marginal_claim_inconclusive():
    """One comparison at p ~ 0.03 is supported alone, but not among six claims that all count."""
    strong = claims.Claim("a", "", "", [claims.Test("x", 1.0, 0.001, 0.999)])
    marginal = claims.Claim("b", "", "", [claims.Test("y", 1.0, 0.03, 0.97)])
    others = [claims.Claim(str(i), "", "", [claims.Test("z", 0.0, 0.5, 0.5)]) for i in range(4)]
    out = claims.verdicts([strong, marginal, *others])
    assert out[0].verdict == claims.SUPPORTED
    assert out[1].p_holm == pytest.approx(0.15) and out[1].verdict == claims.INCONCLUSIVE
    alone = claims.verdicts([claims.Claim("b", "", "", [claims.Test("y", 1.0, 0.03, 0.97)])])
    assert alone[0].verdict == claims.SUPPORTED


def test_controls_differences_and_their_learning():
    doc = _doc({"w_S=1.0": {"w_s": 1.0, "d_end": _around(0.3), "trials_fall": [0.1] * 5},
                "control w_S=1.0": {"w_s": 1.0, "kind": "control", "d_end": _around(0.2),
                                    "trials_fall": [0.2, 0.21, 0.19, 0.2, 0.2],
                                    "e_l_start": [-0.5] * 5, "e_l_end": _around(-0.3)}})
    (row,) = claims.control_differences(doc)
    d, lo, hi = row["distance"]
    assert d == pytest.approx(0.1) and lo < 0.1 < hi
    assert row["falls_per_trial"][0] == pytest.approx(-0.1) and row["falls_per_trial"][2] < 0
    assert row["control_e_l_moved"]
    flat = _doc({"w_S=1.0": {"w_s": 1.0, "d_end": _around(0.3)},
                 "control w_S=1.0": {"w_s": 1.0, "kind": "control", "d_end": _around(0.2),
                                     "e_l_start": _around(-0.5), "e_l_end": _around(-0.5)}})
    assert not claims.control_differences(flat)[0]["control_e_l_moved"]


def test_gates():
    doc = _doc({"w_S=1.0": {"w_s": 1.0, "d_end": _around(0.3), "s_start": [0.5] * 5, "s_end": _around(0.6),
                            "trials_fall": [0.1] * 5},
                "baseline": {"w_s": 0.0, "kind": "baseline", "d_end": _around(0.3), "s_start": _around(0.7)}},
               fit_similarity=_around(0.5))
    g = claims.gates(doc)
    assert g["stock_fall_rate"] == (pytest.approx(0.1), None, True)
    assert g["similarity_rise_w1"][2] and g["baseline_fit_similarity_gain"][0] == pytest.approx(0.2)


def test_beyond_the_paper_robustness():
    groups = {"w_S=0.0": {"w_s": 0.0, "d_end": _around(0.5)}, "w_S=0.6": {"w_s": 0.6, "d_end": _around(0.5)}}
    doc = _doc(groups, robustness=[0.5, 0.6, 0.55, 0.5, 0.6, 0.1, 0.05, 0.1, 0.15, 0.1])
    b = _by_number(claims.robustness_claims(doc))
    assert b["B2"].verdict == claims.SUPPORTED
    assert _by_number(claims.robustness_claims(_doc(groups)))["B2"].verdict == claims.NO_EVIDENCE


def test_baseline_falls_at_matched_distance():
    """Falls fall with D over the proposed runs (falls = 200 x (0.9 - D) of 200 trials): a baseline
    on that line has no excess; one that falls 60 more per run than its D predicts has one."""
    def group(w, ds, extra=0):
        return {"w_s": w, "d_end": ds, "falls": [int(round(M * U * (0.9 - d))) + extra for d in ds]}

    groups = {"w_S=0.0": group(0.0, [0.5, 0.52, 0.48, 0.51, 0.49]), "w_S=0.6": group(0.6, [0.6, 0.62, 0.58, 0.61, 0.59]),
              "w_S=1.0": group(1.0, [0.3, 0.32, 0.28, 0.31, 0.29])}
    on_line = claims.baseline_before_learning(_doc({**groups, "baseline": {**group(0.0, [0.4, 0.42, 0.38, 0.41, 0.39]),
                                                                           "kind": "baseline"}}))
    assert abs(on_line["matched"]["residual"][0]) < 0.01 and on_line["matched"]["slope_per_m"] == pytest.approx(-1.0, abs=0.02)
    above = claims.baseline_before_learning(_doc({**groups, "baseline": {**group(0.0, [0.4, 0.42, 0.38, 0.41, 0.39], 60),
                                                                         "kind": "baseline"}}))
    assert above["matched"]["residual"][0] == pytest.approx(0.3, abs=0.01) and above["matched"]["p"] < 0.001
    assert claims.baseline_before_learning(_doc(groups)) is None
