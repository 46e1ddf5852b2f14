"""The learning report (report.md and its figures) from run directories built through rundir.

Each run directory is made as the trainer makes it, without training: ``rundir.Setup`` of a tiny
config, ``rundir.empty_state`` filled with made-up numbers, ``rundir.build_metrics`` (schema 2).
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from scipy import stats

from mjx_imitation import config as config_lib
from mjx_imitation import package_data, report, rundir
from mjx_imitation.rundir import RunDirError

D0, S0 = 0.1, 0.9
FIT_S = (0.85, 0.88)  # S_m of the baseline's fit updates 0 and 1 (quick.yaml: 2 fit updates)

PAPER_LIKE = {  # every claim of section 5.2 holds: {group: (final distance, falls, change of S)}
    "w_S=0.0": (0.30, 40, -0.05), "w_S=0.3": (0.45, 20, -0.04), "w_S=0.6": (0.50, 8, -0.03),
    "w_S=1.0": (0.20, 2, 0.02), "baseline": (0.60, 150, -0.06),
}
CONTRARY = {  # none of claims 1-4 holds
    "w_S=0.0": (0.50, 2, 0.02), "w_S=0.3": (0.20, 10, 0.03), "w_S=0.6": (0.25, 20, 0.01),
    "w_S=1.0": (0.45, 40, -0.02), "baseline": (0.30, 5, 0.01),
}


def make_run(path, curves, *, runs=2, updates=10, completed=None, M=20, controls=(),
             checkpoint=False):
    """A run directory whose metrics.json rundir.build_metrics wrote from a made-up state.

    curves: {group label: (final distance, falls during learning, change of S_m)}; the w_S values
    and the baseline are those of the labels. Each run's trial fields ramp linearly from
    (D0, S0) at learning update 0 to their end value in the final trial (u = U), with a small
    per-run offset, so the last per_run entry (u = U - 1) differs from the final trial.
    Returns (path, doc, setup, state).
    """
    ws = [float(g.split("=")[1]) for g in curves if g.startswith("w_S=")]
    baseline = "baseline" in curves
    cfg = config_lib.load(package_data.config("quick"), [
        f"sweep.w_s={ws}", f"sweep.runs_per_weight={runs}", f"sweep.baseline={str(baseline).lower()}",
        f"sweep.controls={list(controls)}", f"learning.num_updates={updates}",
        f"learning.num_policies={M}", "trial.walking_steps=1", f"checkpoint_every={updates + 2}"])
    setup = rundir.Setup.of(cfg)
    state = rundir.empty_state(setup)
    U, F, P = updates, setup.fit_updates, setup.layout.size
    done = U if completed is None else completed
    t = np.arange(U + 1) / U  # learning updates 0 .. U
    m = state["metrics"]
    for r, label in enumerate(setup.runs.labels):
        d_end, falls, ds = curves[label]
        k = float(setup.runs.seed[r]) - (runs - 1) / 2
        d = D0 + (d_end - D0) * t + 0.002 * k
        s = S0 + ds * t + 0.0002 * k
        cum = np.round(falls * np.arange(1, U + 1) / U) + (k if falls else 0)
        trial = {"distance": d, "similarity": s, "posture_similarity": s, "motion_similarity": s - 0.8,
                 "e_m": d, "e_l": d, "fell": np.zeros(U + 1)}
        for f, v in trial.items():
            m[f][:, r] = v[:U]
            state["final"][f][r] = v[U]
        per_update = np.diff(cum, prepend=0)
        m["trials_distance"][:, r] = d[:U] - 0.01
        m["trials_similarity"][:, r] = s[:U] - 0.01
        m["trials_e_m"][:, r] = d[:U] - 0.02
        m["trials_e_l"][:, r] = d[:U] - 0.02
        m["trials_falls"][:, r] = per_update
        m["cumulative_falls"][:, r] = cum
        m["trials_fall_fraction"][:, r] = per_update / M
        m["trials_posture_upright"][:, r] = s[:U]
        m["trials_posture_upright_std"][:, r] = 0.01
        m["trials_motion_upright"][:, r] = s[:U] - 0.8
        m["trials_motion_upright_std"][:, r] = 0.02
        m["moved_up"][:, r], m["moved_down"][:, r] = 60 + r, 50
        m["stayed"][:, r] = P - 110 - r
        m["diff_se"][:, r] = 0.1
        state["theta"][r] += 0.001 * r  # every run's own via-points
    if F:
        for j in range(len(np.flatnonzero(setup.runs.baseline))):
            for f in ("similarity", "posture_similarity"):
                state["fit_metrics"][f][:, j] = np.asarray(FIT_S[:F]) + 0.0004 * j
            state["fit_metrics"]["motion_similarity"][:, j] = 0.05 + 0.0004 * j
    state["step"] = np.asarray(F + done, np.int32)
    state["final_done"] = np.asarray(int(done == U), np.int32)
    state["theta_history"][:] = state["theta"]
    demo = {"source": "demonstrator", "start_s": 1.0, "end_s": 9.0, "period_s": 1.1,
            "phase_frac": 0.25, "robot_period_s": 1.0}
    timing = {"first_update_s": {"fit": 12.0, "learn": 11.0}, "update_s": [0.5, 0.5],
              "devices": "1 x cpu:cpu"}
    doc = rundir.build_metrics(setup, state, demo, timing)
    rd = rundir.RunDir(path)
    rd.write_config(cfg)
    rd.write_metrics(doc)
    if checkpoint:
        with rd.checkpointer() as ckpt:
            ckpt.save(int(state["step"]), state)
    return rd.path, rd.read_metrics(), setup, state


def verdicts(a) -> dict[int, str]:
    return {c.number: c.verdict for c in a.claims}


def section(md: str, title: str) -> str:
    m = re.search(rf"\n#+ {re.escape(title)}.*?(?=\n## |\n### |\Z)", md, re.S)
    assert m, f"no section {title!r}"
    return m.group(0)


def claim(md: str, n: int) -> str:
    return section(md, f"Claim {n}:")


@pytest.fixture(scope="module")
def paper_like(tmp_path_factory):
    path, doc, setup, state = make_run(tmp_path_factory.mktemp("report") / "run", PAPER_LIKE,
                                       checkpoint=True)
    return path, doc, setup, state


def test_paper_like_run_supports_every_claim_and_draws_the_figures(paper_like):
    path, doc, _, _ = paper_like
    md = report.write_report(path, robustness=False).read_text()
    for n in (1, 2, 3, 4, 5, 6):
        assert "**Reading of the final trial: supported.**" in claim(md, n), claim(md, n)
        assert "Mechanism:" in claim(md, n)
    for name in report.FIGURES.values():
        png = path / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
        assert f"]({name})" in md
    assert "rho = -1.000" in md
    assert "ratio baseline / proposed = 8.57" in md  # 150 / mean(40, 20, 8, 2) per 200 trials
    assert "Partial run" not in md and "## Fall-penalty controls" not in md
    assert "M (perturbed via-point sets per update): 20" in md
    assert "period tau_m (s): 1.100" in md
    assert "first fit update (includes compiling): 12.00 s" in md
    assert "Not computed (`write_report(..., robustness=False)`)" in section(md, "Robustness")


def test_end_of_learning_numbers_are_the_final_trial(paper_like):
    path, doc, _, _ = paper_like
    a = report.analyse(path)
    final = doc["final"]["per_run"]
    for g in a.groups:
        for f in rundir.trial_fields():
            np.testing.assert_array_equal(g.values(f), [final[f][r] for r in g.rows])
        np.testing.assert_array_equal(g.values("start_distance"),
                                      [doc["per_run"]["distance"][r][0] for r in g.rows])
    # the end table shows the final trial (0.500 +- 0.001), not the last per_run entry (0.460)
    md = report.render_markdown(a)
    table = section(md, "Groups at the end of learning")
    assert re.search(r"\| w_S=0\.6 \| 2 \| 0\.500 ± 0\.001 \| 0/2 \| 0\.0400 ± 0\.0035 \|", table)
    g = a.group("w_S=0.6")
    last = np.mean([doc["per_run"]["distance"][r][-1] for r in g.rows])
    assert f"{last:.3f}" == "0.460" and "| 0.460" not in table
    # claim 1 quotes the final distances; the curves end with the final trial at u = U
    assert "- w_S = 0.6: 0.500 ± 0.001 m" in claim(md, 1)
    x, values = report.curve(doc, "distance")
    assert x.tolist() == list(range(11)) and values.shape == (10, 11)
    np.testing.assert_array_equal(values[:, -1], final["distance"])
    x, values = report.curve(doc, "falls_per_trial")
    assert x.tolist() == list(range(10))
    np.testing.assert_allclose(values[:, -1], np.array(doc["per_run"]["cumulative_falls"])[:, -1] / 200)


def test_contrary_run_supports_no_claim(tmp_path):
    path, *_ = make_run(tmp_path / "run", CONTRARY)
    md = report.write_report(path, robustness=False).read_text()
    for n in (1, 2, 3, 4):
        assert "**Reading of the final trial: not supported.**" in claim(md, n), claim(md, n)
    assert "rho = +1.000" in md


def test_fall_penalty_controls_section(tmp_path):
    curves = dict(PAPER_LIKE, **{"control w_S=0.6": (0.40, 9, -0.03)})
    path, doc, setup, _ = make_run(tmp_path / "run", curves, controls=(0.6,), runs=3)
    a = report.analyse(path)
    assert [g.label for g in a.controls] == ["control w_S=0.6"]
    assert a.weight(0.6, "control").w_s == pytest.approx(0.6)
    md = report.write_report(path, robustness=False).read_text()
    text = section(md, "Fall-penalty controls")
    final = np.array(doc["final"]["per_run"]["distance"])
    rows = [r["index"] for r in doc["runs"] if r["group"] == "w_S=0.6"]
    ctl = [r["index"] for r in doc["runs"] if r["group"] == "control w_S=0.6"]
    p = stats.ttest_ind(final[rows], final[ctl], equal_var=False).pvalue
    assert f"| 0.6 | final D (m) | 0.500 ± 0.002 | 0.400 ± 0.002 | +0.100 | {p:.2g} | yes |" in text
    assert ("- w_S = 0.6: the similarity term changes what is learned beyond its fall penalty in "
            "final D (m)") in text
    # the controls are a second series, not a w_S group of their own: claims use w_S groups only
    assert "control" not in claim(md, 1).split("Mechanism")[0]
    assert "Against the fall-penalty controls" in claim(md, 2)
    # a run without controls has no such section
    assert "Fall-penalty controls" not in report.render_markdown(
        report.analyse(make_run(tmp_path / "plain", PAPER_LIKE)[0]))


def test_baseline_fit_section_gain_and_standard_error(paper_like):
    path, *_ = paper_like
    text = section(report.render_markdown(report.analyse(path)), "Baseline fit")
    # before: fit update 0 of each baseline run; after: its learning update 0
    before, after = np.array([0.85, 0.8504]), np.array([0.8999, 0.9001])
    gains = after - before
    se = gains.std(ddof=1) / math.sqrt(2)
    assert (f"| S_m (posture, fitted) | {before.mean():.4f} ± {before.std(ddof=1):.4f} | "
            f"{after.mean():.4f} ± {after.std(ddof=1):.4f} | {gains.mean():+.4f} | {se:.4f} | yes |") in text


def test_learning_you_can_see_section(paper_like):
    path, *_ = paper_like
    text = section(report.render_markdown(report.analyse(path)), "Learning you can see")
    assert "fig_learning.png" in text and "S posture (used)" in text and "S motion |" in text
    # run 0 and 1 of w_S=0.0 moved 60 / 61 up, 50 down; stayed P - 110 - r; diff_se 0.1
    assert re.search(r"\| w_S=0\.0 \| 60\.5 \| 50\.0 \| 99\.5 \| 0\.1000 \| 0\.200 -> 0\.200 \|", text)
    # E_L of the perturbed trials ramps by (0.30 - 0.10) u / U: the mean over updates 0-9 less
    # update 0 is 0.2 x 4.5 / 10 = 0.09 in every run (SE 0); S of w_S = 0 falls by 0.05 x 0.45
    assert "| w_S=0.0 | +0.0900 ± 0.0000 | yes | -0.0225 ± 0.0000 | no |" in text


def test_bands_are_clipped_to_the_valid_range(paper_like):
    m, lo, hi = report.band([[0.99, 0.0], [0.9, 0.4]], upper=1.0, lower=0.0)
    np.testing.assert_allclose(m, [0.945, 0.2])
    assert hi[0] == 1.0 and lo[1] == 0.0
    path, doc, _, _ = paper_like
    doc = json.loads(json.dumps(doc))
    for i, row in enumerate(doc["per_run"]["similarity"]):  # S near 1, spread over runs 0.05
        doc["per_run"]["similarity"][i] = [0.95 + (0.04 if i % 2 else -0.04)] * len(row)
    doc["final"]["per_run"]["similarity"] = [0.99, 0.93] * (len(doc["runs"]) // 2)
    for i, row in enumerate(doc["per_run"]["cumulative_falls"]):  # falls 0 or many
        doc["per_run"]["cumulative_falls"][i] = [0.0 if i % 2 else 10.0 * (u + 1) for u in range(len(row))]
    a = report.analyse(doc)
    for key, lower, upper in (("similarity", -np.inf, 1.0), ("falls_per_trial", 0.0, 1.0)):
        c = next(c for c in report.CURVES if c.key == key)
        x, values = a.curve(key)
        _, lo_raw, hi_raw = report.band(values[a.group("w_S=0.0").rows])
        assert hi_raw.max() > upper or lo_raw.min() < lower  # the band would leave the range
        fig = report.curve_figure(a, c)
        bands = [p.vertices[:, 1] for ax in fig.axes for coll in ax.collections for p in coll.get_paths()]
        assert bands and all(v.max() <= upper + 1e-12 and v.min() >= lower - 1e-12 for v in bands)
        assert all(ax.get_ylabel() == "" for ax in fig.axes)  # one shared label, with its unit
        label = fig.get_supylabel()
        assert label and (key != "falls_per_trial" or "per perturbed trial" in label)


def test_summary_figure_has_95_percent_t_intervals(paper_like):
    path, *_ = paper_like
    a = report.analyse(path)
    m, h, n = report.t_interval([1.0, 2.0, 3.0])
    assert (m, n) == (2.0, 3) and h == pytest.approx(stats.t.ppf(0.975, 2) / math.sqrt(3))
    fig = report.summary_figure(a)
    axes = [ax for ax in fig.axes if ax.get_xlabel()]
    assert len(axes) == 3 and all("w_S" in ax.get_xlabel() for ax in axes)
    assert [t.get_text() for t in axes[0].get_xticklabels()][-1] == "baseline"
    assert "(m)" in axes[0].get_ylabel() and "per perturbed trial" in axes[1].get_ylabel()


def test_evaluate_stores_the_replay_of_the_exported_via_points_and_the_report_shows_it(paper_like, monkeypatch):
    """``evaluate`` replays the final checkpoint's via-points (the exported ones) of every run and the
    stock walk; the report shows each group's best run (the one export picks) from what was stored,
    simulating nothing itself."""
    from mjx_imitation import robustness
    from mjx_imitation.rundir import evaluation as run_evaluation

    path, doc, setup, state = paper_like
    seen = {}

    def run_replays(s, thetas):
        assert s.cfg == setup.cfg
        seen["thetas"] = np.asarray(thetas)
        R = len(thetas)
        return {"seconds": 0.5, "conditions": 36, "engine": "mujoco",
                "stock": {"fall_fraction": 0.0, "fall_fraction_se": 0.0, "distance_mean_m": 0.1, "distance_se_m": 0.0},
                "per_run": {"fall_fraction": [0.25] * R, "fall_fraction_se": [0.07] * R,
                            # falling with the run's index: each group's first run is the best over the set
                            "distance_mean_m": [round(0.5 - 0.01 * r, 6) for r in range(R)],
                            "distance_se_m": [0.01] * R}}

    monkeypatch.setattr(robustness, "run_replays", run_replays)
    monkeypatch.setattr(run_evaluation, "reachable", lambda setup, demo: {"posture": 0.95, "stock_posture": 0.94})
    monkeypatch.setattr(rundir.RunDir, "load_demonstration", lambda self: "demo")
    run_evaluation.evaluate(path, log=lambda m: None)
    np.testing.assert_array_equal(seen["thetas"], state["theta"])
    stored = rundir.RunDir(path).read_evaluation()
    assert stored["reachable"] == {"posture": 0.95, "stock_posture": 0.94}
    md = report.write_report(path).read_text()
    groups = report.analyse(path).groups
    by_trial = report.best_runs(doc)  # metrics.json holds no replay: the best final E_M
    e_m = np.array(doc["final"]["per_run"]["e_m"])
    for g in groups:
        assert by_trial[g.label] == g.rows[int(np.argmax(e_m[g.rows]))]
    # with the stored replay, as export picks: the best E_M over the set (the group's first run)
    # among the walks whose final trial did not fall
    best = report.best_runs(doc, stored["robustness"])
    stood = [r for r in range(len(doc["runs"])) if not doc["final"]["per_run"]["fell"][r]]
    want = {g.label: next((r for r in g.rows if r in stood), g.rows[0]) for g in groups}
    assert best == want and best != by_trial
    text = section(md, "Robustness")
    assert "(36 conditions)" in text and "The stock walk falls in 0.000 of them." in text
    r = best["w_S=0.6"]
    penalty = doc["config"]["evaluation"]["fall_penalty_m"]
    row = (f"| w_S=0.6 | {r} ({doc['runs'][r]['seed']}) | {doc['final']['per_run']['distance'][r]:.3f} | "
           f"{e_m[r]:.3f} | 0.250 | {0.5 - 0.01 * r:.3f} ± 0.010 | {0.5 - 0.01 * r - 0.25 * penalty:.3f} |")
    assert row in text, (row, text)
    assert "0.9500" in section(md, "Baseline fit")
    rundir.RunDir(path).write_evaluation({})  # nothing stored: the report says how to get it
    md = report.write_report(path).read_text()
    assert ("Not stored in the run: training stores it (evaluate_robustness: true), or run "
            f"`mjx-imitation evaluate {path}`.") in section(md, "Robustness")
    assert f"not computed: run `mjx-imitation evaluate {path}`" in section(md, "Baseline fit")


def test_evaluate_refuses_a_run_that_has_not_finished(tmp_path):
    from mjx_imitation.rundir import evaluation as run_evaluation

    path, *_ = make_run(tmp_path / "run", {"w_S=0.6": PAPER_LIKE["w_S=0.6"]}, runs=1, updates=10, completed=4)
    with pytest.raises(run_evaluation.NotFinishedError, match=r"the run has no final trial yet \(4 of 10 learning"):
        run_evaluation.evaluate(path, log=lambda m: None)


def test_partial_run_single_run_no_baseline_and_nulls(tmp_path):
    curves = {k: v for k, v in PAPER_LIKE.items() if k != "baseline"}
    path, doc, *_ = make_run(tmp_path / "run", curves, runs=1, updates=10, completed=4)
    assert doc["final"] is None and doc["completed_updates"] == 4
    doc["per_run"]["distance"][0][1] = None  # JSON null (non-finite values are written so)
    rundir.RunDir(path).write_metrics(doc)
    a = report.analyse(path)
    md = report.write_report(path).read_text()
    assert "**Partial run:** 4 of 10 learning updates completed and no trial" in md
    assert "No conventional baseline" in md and "missing or non-finite" in md
    for n in (1, 4, 5, 6):
        assert verdicts(a)[n] == "inconclusive (learning not finished: 4 of 10 updates, no final trial yet)"
    assert verdicts(a)[2] == "supported"  # falls during learning: over the 4 updates done
    assert verdicts(a)[3] == "inconclusive (no baseline group in this run)"
    rows = [line for line in section(md, "Groups at the end of learning").splitlines()
            if line.startswith("| w_S=")]
    assert len(rows) == 4 and all("| n/a |" in r and "±" not in r for r in rows)
    assert "no final trial yet" in section(md, "Robustness")
    for name in report.FIGURES.values():
        assert (path / name).stat().st_size > 0


def test_no_update_and_missing_endpoints_are_inconclusive(tmp_path):
    path, *_ = make_run(tmp_path / "two", {"w_S=0.3": (0.4, 3, -0.01), "w_S=0.6": (0.5, 2, -0.02)})
    v = verdicts(report.analyse(path))
    assert v[1] == "inconclusive (no w_S = 0 and no w_S = 1 group with finite distances)"
    assert v[2].startswith("inconclusive (only 2 w_S group(s)")
    assert v[4] == "inconclusive (no w_S = 1 group to test the exception)"
    path, *_ = make_run(tmp_path / "none", PAPER_LIKE, completed=0)
    md = report.write_report(path, robustness=False).read_text()
    assert "0 of 10 learning updates completed" in md
    assert all(c.verdict.startswith("inconclusive") for c in report.analyse(path).claims)
    assert all((path / n).stat().st_size > 0 for n in report.FIGURES.values())


def test_missing_or_malformed_metrics_raise_run_dir_error(tmp_path, paper_like):
    with pytest.raises(RunDirError, match=re.escape(str(tmp_path / "metrics.json"))):
        report.write_report(tmp_path)
    (tmp_path / "metrics.json").write_text("{not json")
    with pytest.raises(RunDirError, match=r"metrics\.json:1: not valid JSON"):
        report.write_report(tmp_path)
    doc = json.loads((paper_like[0] / "metrics.json").read_text())
    for change, message in ((lambda d: d.update(schema_version=1), "schema_version 1"),
                            (lambda d: d["per_run"].pop("cumulative_falls"),
                             "per_run lacks the field 'cumulative_falls'"),
                            (lambda d: d["per_run"]["distance"].pop(),
                             r"per_run\.distance must list 10 runs")):
        bad = json.loads(json.dumps(doc))
        change(bad)
        (tmp_path / "metrics.json").write_text(json.dumps(bad))
        with pytest.raises(RunDirError, match=message):
            report.write_report(tmp_path)
    assert not (tmp_path / "report.md").exists()
