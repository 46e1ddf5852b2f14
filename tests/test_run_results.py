"""rundir.results: the best run of each group, by its final walk's E_M over the robustness set
(among the walks whose final trial did not fall) when the run holds that replay, else by its one
final trial. Values worked out by hand."""

import numpy as np

from mjx_imitation.rundir import results


def doc(final_e_m, robustness=None, penalty=0.16, fell=(0.0, 0.0, 0.0, 0.0)):
    """A minimal metrics.json document: two groups of two runs, a final trial."""
    runs = [{"group": "w_S=0.0"}, {"group": "w_S=0.0"}, {"group": "w_S=0.6"}, {"group": "w_S=0.6"}]
    out = {"runs": runs, "groups": ["w_S=0.0", "w_S=0.6"], "config": {"evaluation": {"fall_penalty_m": penalty}},
           "per_run": {"e_m": [[0.0, 0.0]] * 4}, "final": {"update": 2, "per_run": {"e_m": final_e_m, "fell": list(fell)}}}
    if robustness is not None:
        out["robustness"] = {"per_run": robustness}
    return out


# run 0 went farthest in its one trial, but falls in a third of the set; run 1 falls in none
REPLAY = {"distance_mean_m": [0.95, 0.80, 0.50, 0.60], "fall_fraction": [1 / 3, 0.0, 0.0, 0.5]}


def test_e_m_over_the_set_is_the_mean_distance_less_the_fall_penalty_times_the_fall_fraction():
    got = results.robust_e_m(doc([1.4, 1.0, 0.7, 0.6], REPLAY))
    # 0.95 - 0.16/3 = 0.896667; 0.80; 0.50; 0.60 - 0.08 = 0.52
    np.testing.assert_allclose(got, [0.95 - 0.16 / 3, 0.80, 0.50, 0.52], atol=1e-12)


def test_the_best_run_is_chosen_over_the_set_not_by_its_one_trial():
    d = doc([1.4, 1.0, 0.7, 0.6], REPLAY)
    assert results.best_runs(d) == {"w_S=0.0": 0, "w_S=0.6": 3}  # 0.897 > 0.80; 0.52 > 0.50
    harsh = doc([1.4, 1.0, 0.7, 0.6], REPLAY, penalty=0.6)  # 0.95 - 0.2 = 0.75 < 0.80; 0.30 < 0.50
    assert results.best_runs(harsh) == {"w_S=0.0": 1, "w_S=0.6": 2}
    assert results.best_e_m(harsh)[2] == "E_M over the robustness set"


def test_without_a_replay_the_best_run_is_the_best_final_trial():
    d = doc([1.4, 1.0, 0.6, 0.7])
    assert results.robust_e_m(d) is None
    assert results.best_runs(d) == {"w_S=0.0": 0, "w_S=0.6": 3}
    assert results.best_e_m(d)[2] == "final E_M"


def test_a_replay_given_beside_the_document_is_used_and_one_of_other_runs_is_not():
    d = doc([1.4, 1.0, 0.7, 0.6])
    assert results.best_runs(d, {"per_run": {**REPLAY}}) == {"w_S=0.0": 0, "w_S=0.6": 3}
    short = {"per_run": {"distance_mean_m": [0.1, 0.9], "fall_fraction": [0.0, 0.0]}}  # 2 runs of 4
    assert results.robust_e_m(d, short) is None
    assert results.best_runs(d, short) == {"w_S=0.0": 0, "w_S=0.6": 2}


def test_a_missing_value_counts_as_worst():
    replay = {"distance_mean_m": [None, 0.1, 0.5, 0.6], "fall_fraction": [0.0, 0.0, None, 0.0]}
    assert results.best_runs(doc([1.4, 1.0, 0.7, 0.6], replay)) == {"w_S=0.0": 1, "w_S=0.6": 3}


def test_a_walk_that_fell_in_its_final_trial_is_chosen_only_when_every_walk_of_its_group_did():
    # run 0 is the best over the set (0.897) but fell in its final trial; in w_S=0.6 both fell
    d = doc([1.4, 1.0, 0.7, 0.6], REPLAY, fell=(1.0, 0.0, 1.0, 1.0))
    assert results.best_runs(d) == {"w_S=0.0": 1, "w_S=0.6": 3}
    assert results.best_of([0.9, 0.8, 0.5, 0.52], [0, 1], [False, True, False, False]) == 1
    assert results.best_of([0.9, 0.8, 0.5, 0.52], [2, 3], [False, True, False, False]) == 3  # none eligible
