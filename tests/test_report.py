"""The learning report (paper Figs. 11-14 and report.md) from synthetic metrics.json files."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from mjx_imitation import report
from mjx_imitation.errors import ConfigError

FIELDS = ["distance", "similarity", "e_m", "e_l", "fell", "trials_distance", "trials_similarity",
          "trials_e_m", "trials_e_l", "trials_falls", "cumulative_falls"]


def _label(w):
    return f"w_S={w:.1f}"


def make_metrics(*, distance, falls, s_change, runs=2, updates=10, num_updates=None,
                 baseline=None, s0=0.9, d0=0.1):
    """A metrics.json dict shaped like train._write_metrics writes.

    distance / falls / s_change: {w_S: end value of distance, final cumulative falls, change of S}
    baseline: None, or a dict with the same three keys (scalars) for the conventional baseline.
    Every run's curve is a ramp from the start value to its end value over ``updates`` updates,
    with a small per-run offset.
    """
    num_updates = updates if num_updates is None else num_updates
    groups = [(w, _label(w), False, distance[w], falls[w], s_change[w]) for w in distance]
    if baseline is not None:
        groups.append((0.0, "baseline", True, baseline["distance"], baseline["falls"],
                       baseline["s_change"]))
    run_list, per_run = [], {f: [] for f in FIELDS}
    ramp = np.linspace(0.0, 1.0, updates) if updates > 1 else np.ones(updates)
    for w, lab, is_base, d_end, f_end, ds in groups:
        for k in range(runs):
            i = len(run_list)
            run_list.append({"index": i, "group": lab, "w_s": w, "seed": k, "baseline": is_base})
            off = 0.002 * (k - (runs - 1) / 2)
            d = d0 + (d_end - d0) * ramp + off
            s = s0 + ds * ramp + off / 10
            cf = np.round(f_end * ramp) + (k - (runs - 1) / 2 if f_end else 0)
            cols = {"distance": d, "similarity": s, "e_m": d, "e_l": (1 - w) * d + w * s,
                    "fell": np.zeros(updates), "trials_distance": d, "trials_similarity": s,
                    "trials_e_m": d, "trials_e_l": d, "trials_falls": np.diff(cf, prepend=0),
                    "cumulative_falls": cf}
            for f in FIELDS:
                per_run[f].append([round(float(v), 6) for v in cols[f]])
    base_rows = [r["index"] for r in run_list if r["baseline"]]
    fit_u = 3
    return {
        "config": {"seed": 0, "motion": "walk", "trial": {"walking_steps": 10},
                   "learning": {"num_policies": 100, "num_updates": num_updates, "epsilon_deg": 3.0,
                                "eta_deg": 1.5, "step_rule": "paper"},
                   "evaluation": {"distance_scale_m": 0.16},
                   "sweep": {"w_s": list(distance), "runs_per_weight": runs,
                             "baseline": baseline is not None, "baseline_fit_updates": fit_u}},
        "completed_updates": updates,
        "num_updates": num_updates,
        "runs": run_list,
        "groups": [g[1] for g in groups],
        "fields": FIELDS,
        "per_run": per_run,
        "baseline_fit": {
            "completed_updates": fit_u if base_rows else 0,
            "num_updates": fit_u if base_rows else 0,
            "runs": base_rows,
            "per_run": {f: [[0.85, 0.88, 0.9] if f == "similarity" else [0.0, 0.0, 0.0]
                            for _ in base_rows] for f in FIELDS},
        },
        "parameters": ["hip.0", "knee.0"],
        "demonstration": {"source": "demonstrator", "start_s": 1.0, "end_s": 9.0, "period_s": 1.1,
                          "phase_frac": 0.25, "robot_period_s": 1.0},
        "trial": {"seconds": 5.0, "control_steps": 250, "physics_steps": 1000},
        "timing": {"first_update_of_phase_s": {"fit": 12.0, "learn": 11.0}, "mean_update_s": 0.5, "device": "cpu:cpu"},
    }


PAPER_LIKE = dict(  # every claim of section 5.2 holds
    distance={0.0: 0.30, 0.3: 0.45, 0.6: 0.50, 1.0: 0.20},
    falls={0.0: 40, 0.3: 20, 0.6: 8, 1.0: 2},
    s_change={0.0: -0.05, 0.3: -0.04, 0.6: -0.03, 1.0: 0.02},
    baseline={"distance": 0.6, "falls": 150, "s_change": -0.06},
)
CONTRARY = dict(  # none of claims 1-4 holds
    distance={0.0: 0.50, 0.3: 0.20, 0.6: 0.25, 1.0: 0.45},
    falls={0.0: 2, 0.3: 10, 0.6: 20, 1.0: 40},
    s_change={0.0: 0.02, 0.3: 0.03, 0.6: 0.01, 1.0: -0.02},
    baseline={"distance": 0.3, "falls": 5, "s_change": 0.01},
)


def write(tmp_path, metrics, name="run"):
    d = tmp_path / name
    d.mkdir()
    (d / "metrics.json").write_text(json.dumps(metrics))
    return d


def verdicts(a) -> dict[int, str]:
    return {c.number: c.verdict for c in a.claims}


def section(md: str, n: int) -> str:
    m = re.search(rf"### Claim {n}:.*?(?=\n### |\n## )", md, re.S)
    assert m, f"no section for claim {n}"
    return m.group(0)


def test_paper_like_run_supports_every_claim_and_draws_the_figures(tmp_path):
    d = write(tmp_path, make_metrics(**PAPER_LIKE))
    path = report.write_report(d)
    assert path == d / "report.md"
    md = path.read_text()
    for n in (1, 2, 3, 4, 5, 6):
        assert "**Verdict: supported.**" in section(md, n), section(md, n)
    for name in report.FIGURES.values():
        png = d / name
        assert png.exists() and png.stat().st_size > 1000
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({name})" in md
    # the numbers behind the verdicts are in the text
    assert "rho = -1.000" in md
    assert "ratio baseline / proposed = 8.57" in md  # 150 / mean(40, 20, 8, 2)
    assert "current via-points" in md
    assert "Partial run" not in md
    # table: one row per group with mean ± std over 2 runs; config, demonstration, fit, timing
    assert re.search(r"\| w_S=0\.6 \| 2 \| 0\.500 ± 0\.001 \| 8\.0 ± 0\.7 \|", md)
    assert "| baseline | 2 |" in md
    assert "M (perturbed via-point sets per update): 100" in md
    assert "10 walking steps" in md
    assert "period tau_m (s): 1.100" in md
    assert "S_m of the stock via-points (fit update 0): 0.8500" in md
    assert "first fit update (includes compiling): 12.00 s" in md


def test_contrary_run_supports_no_claim(tmp_path):
    md = report.write_report(write(tmp_path, make_metrics(**CONTRARY))).read_text()
    for n in (1, 2, 3, 4):
        assert "**Verdict: not supported.**" in section(md, n), section(md, n)
    assert "rho = +1.000" in md


def test_verdicts_from_analyse_and_mixed_cases():
    a = report.analyse(make_metrics(**PAPER_LIKE))
    assert verdicts(a)[1] == "supported"
    # only the best interior weight beats both endpoints -> inconclusive
    m = dict(PAPER_LIKE, distance={0.0: 0.30, 0.3: 0.10, 0.6: 0.50, 1.0: 0.20})
    v = verdicts(report.analyse(make_metrics(**m)))
    assert v[1].startswith("inconclusive (only the best interior weight (w_S = 0.6)")
    # baseline falls 1.5 times as often: more, but not "far more"
    m = dict(PAPER_LIKE, baseline={"distance": 0.6, "falls": 26, "s_change": -0.06})
    assert verdicts(report.analyse(make_metrics(**m)))[3].startswith("inconclusive (the baseline "
                                                                     "falls more often, but only")
    # a weak negative trend in falls
    m = dict(PAPER_LIKE, falls={0.0: 20, 0.3: 40, 0.6: 2, 1.0: 8})
    v = verdicts(report.analyse(make_metrics(**m)))
    assert v[2].startswith("inconclusive (the rank correlation is negative but weak")
    # S falls for w_S = 1 too -> the exception does not hold
    m = dict(PAPER_LIKE, s_change={0.0: -0.05, 0.3: -0.04, 0.6: -0.03, 1.0: -0.01})
    assert verdicts(report.analyse(make_metrics(**m)))[4] == "not supported"
    # one of four other curves does not decrease -> inconclusive
    m = dict(PAPER_LIKE, s_change={0.0: -0.05, 0.3: 0.01, 0.6: -0.03, 1.0: 0.02})
    assert verdicts(report.analyse(make_metrics(**m)))[4].startswith("inconclusive (S decreased "
                                                                     "for most")
    # nobody fell at all
    m = dict(PAPER_LIKE, falls={0.0: 0, 0.3: 0, 0.6: 0, 1.0: 0},
             baseline={"distance": 0.6, "falls": 0, "s_change": -0.06})
    v = verdicts(report.analyse(make_metrics(**m)))
    assert v[2].startswith("inconclusive (no learning run fell")
    assert v[3] == "inconclusive (no run fell during learning)"


def test_missing_or_malformed_metrics_raise_config_error_with_the_path(tmp_path):
    with pytest.raises(ConfigError, match=re.escape(str(tmp_path / "metrics.json"))):
        report.write_report(tmp_path)
    with pytest.raises(ConfigError, match="does not exist"):
        report.write_report(tmp_path / "nope")
    (tmp_path / "metrics.json").write_text("{not json")
    with pytest.raises(ConfigError, match=r"metrics\.json: not readable as JSON"):
        report.write_report(tmp_path)
    m = make_metrics(**PAPER_LIKE)
    del m["per_run"]["cumulative_falls"]
    (tmp_path / "metrics.json").write_text(json.dumps(m))
    with pytest.raises(ConfigError, match="per_run lacks the field 'cumulative_falls'"):
        report.write_report(tmp_path)
    m = make_metrics(**PAPER_LIKE)
    m["per_run"]["distance"] = m["per_run"]["distance"][:-1]
    (tmp_path / "metrics.json").write_text(json.dumps(m))
    with pytest.raises(ConfigError, match=r"per_run\.distance must hold one list per run \(10\)"):
        report.write_report(tmp_path)
    assert not (tmp_path / "report.md").exists()


def test_partial_run_single_run_no_baseline_and_nulls(tmp_path):
    m = make_metrics(**{k: v for k, v in PAPER_LIKE.items() if k != "baseline"}, runs=1,
                     updates=4, num_updates=100)
    m["per_run"]["distance"][0][1] = None  # JSON null (the trainer writes NaN as null)
    m["per_run"]["similarity"][2] = [None] * 4  # a run with no similarity at all
    md = report.write_report(write(tmp_path, m)).read_text()
    assert "**Partial run:** 4 of 100 learning updates completed" in md
    assert "4 of 100 learning updates" in md
    assert "No conventional baseline" in md
    assert "**Verdict: inconclusive (no baseline group in this run).**" in section(md, 3)
    assert "missing or non-finite" in md
    # one run per group: values without ± in the table; the run without S shows n/a
    rows = [line for line in md.splitlines() if line.startswith("| w_S=")]
    assert len(rows) == 4 and not any("±" in r for r in rows)
    assert rows[2].endswith("| n/a |")
    for name in report.FIGURES.values():
        assert (tmp_path / "run" / name).stat().st_size > 0


def test_missing_endpoints_and_no_updates_are_inconclusive(tmp_path):
    m = make_metrics(distance={0.3: 0.4, 0.6: 0.5}, falls={0.3: 3, 0.6: 2},
                     s_change={0.3: -0.01, 0.6: -0.02})
    v = verdicts(report.analyse(m))
    assert v[1] == "inconclusive (no w_S = 0 and no w_S = 1 group with finite distances)"
    assert v[2].startswith("inconclusive (only 2 w_S group(s)")
    assert v[4] == "inconclusive (no w_S = 1 group to test the exception)"
    m = make_metrics(**PAPER_LIKE, updates=0, num_updates=10)
    d = write(tmp_path, m)
    md = report.write_report(d).read_text()
    assert "0 of 10 learning updates completed" in md
    assert all(c.verdict.startswith("inconclusive") for c in report.analyse(d).claims)
    assert all((d / n).stat().st_size > 0 for n in report.FIGURES.values())


def test_spearman_matches_the_textbook_values():
    assert report.spearman([0, 1, 2, 3], [9, 5, 3, 1]) == pytest.approx(-1.0)
    # ties share their mean rank: ranks y = (1.5, 1.5, 3, 4) -> Pearson of the ranks
    rx, ry = np.array([1, 2, 3, 4.0]), np.array([1.5, 1.5, 3, 4])
    assert report.spearman([0, 1, 2, 3], [2, 2, 5, 7]) == pytest.approx(np.corrcoef(rx, ry)[0, 1])
    assert math.isnan(report.spearman([0, 1, 2], [4, 4, 4]))
