"""The Kohl & Stone ask/tell pair (Eqs. 8-10) and the trial evaluations E_L, E_M (Eqs. 11-12).

Every expected value is worked out by hand in the comments.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_imitation import evaluation
from mjx_imitation.learning import policy_gradient as pg

ETA = 0.05


def _params(num_params, eta=ETA, epsilon=0.1, lower=-1.0, upper=1.0, z=2.0):
    return pg.KohlStoneParams(
        epsilon=jnp.float32(epsilon), eta=jnp.float32(eta),
        lower=jnp.full((num_params,), lower, jnp.float32), upper=jnp.full((num_params,), upper, jnp.float32),
        significance_z=jnp.float32(z),
    )


# --- ask (Eqs. 8-9) ---------------------------------------------------------------------------

def test_ask_shapes_signs_and_candidates():
    theta = jnp.array([0.0, 0.5, -0.2], jnp.float32)
    candidates, signs = pg.ask(jax.random.PRNGKey(0), pg.init(theta), _params(3), 7)
    assert candidates.shape == (7, 3) and signs.shape == (7, 3) and signs.dtype == jnp.int8
    assert set(np.unique(np.asarray(signs))) <= {-1, 0, 1}
    np.testing.assert_allclose(candidates, theta + 0.1 * np.asarray(signs, np.float32), atol=1e-7)


def test_ask_draws_each_sign_with_probability_one_third():
    _, signs = pg.ask(jax.random.PRNGKey(1), pg.init(jnp.zeros(10)), _params(10), 3000)
    signs = np.asarray(signs)
    for value in (-1, 0, 1):
        # 30,000 draws: the standard deviation of a frequency is sqrt(1/3 * 2/3 / 30000) = 0.0027.
        assert abs(np.mean(signs == value) - 1 / 3) < 0.015


def test_ask_clips_to_the_joint_limits():
    # theta_0 sits at its upper limit 1.0, theta_1 0.05 above its lower limit -1.0 (eps = 0.1):
    # +eps on theta_0 is clipped back to 1.0, -eps on theta_1 to -1.0.
    theta = jnp.array([1.0, -0.95], jnp.float32)
    candidates, signs = pg.ask(jax.random.PRNGKey(2), pg.init(theta), _params(2), 50)
    candidates, signs = np.asarray(candidates), np.asarray(signs)
    expect0 = np.where(signs[:, 0] > 0, 1.0, np.where(signs[:, 0] < 0, 0.9, 1.0))
    expect1 = np.where(signs[:, 1] < 0, -1.0, np.where(signs[:, 1] > 0, -0.85, -0.95))
    np.testing.assert_allclose(candidates[:, 0], expect0, atol=1e-6)
    np.testing.assert_allclose(candidates[:, 1], expect1, atol=1e-6)
    assert (signs[:, 0] > 0).any() and (signs[:, 1] < 0).any()  # the clipped cases were drawn


def test_ask_same_key_same_result_other_key_other_result():
    state, params = pg.init(jnp.zeros(5)), _params(5)
    a = pg.ask(jax.random.PRNGKey(3), state, params, 20)
    b = pg.ask(jax.random.PRNGKey(3), state, params, 20)
    c = pg.ask(jax.random.PRNGKey(4), state, params, 20)
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[0], b[0])
    assert not np.array_equal(a[1], c[1])


# --- averages ---------------------------------------------------------------------------------

def test_averages_by_hand():
    # M = 4 policies, P = 2 parameters, scores s = [1, 3, 2, 6].
    # Parameter 0: signs [+, +, -, -]: A+ = (1 + 3)/2 = 2, A- = (2 + 6)/2 = 4, the 0 group is
    #   empty (-inf); var+ = ((1-2)^2 + (3-2)^2)/1 = 2, var- = ((2-4)^2 + (6-4)^2)/1 = 8,
    #   SE^2 = 2/2 + 8/2 = 5.
    # Parameter 1: signs [0, +, 0, -]: A+ = 3, A0 = (1 + 2)/2 = 1.5, A- = 6; n+ = n- = 1: SE = inf.
    signs = jnp.array([[1, 0], [1, 1], [-1, 0], [-1, -1]], jnp.int8)
    avg = pg.averages(signs, jnp.array([1.0, 3.0, 2.0, 6.0]))
    np.testing.assert_allclose(avg.plus, [2.0, 3.0])
    np.testing.assert_allclose(avg.zero, [-np.inf, 1.5])
    np.testing.assert_allclose(avg.minus, [4.0, 6.0])
    np.testing.assert_array_equal(avg.count_plus, [2, 1])
    np.testing.assert_array_equal(avg.count_zero, [0, 2])
    np.testing.assert_array_equal(avg.count_minus, [2, 1])
    np.testing.assert_allclose(avg.diff_se, [math.sqrt(5.0), np.inf], rtol=1e-6)
    # Both parameters: A- beats A0 and A+, so a = A+ - A- = [2 - 4, 3 - 6].
    np.testing.assert_allclose(pg.adjustment(avg), [-2.0, -3.0])


# --- tell (Eq. 10 and the other rules) --------------------------------------------------------

# M = 6 policies with scores s = [0, 1, 2, 3, 4, 5]; one column per case.
SCORES = jnp.arange(6, dtype=jnp.float32)
CASES = {
    # A- = (0+1)/2 = 0.5, A0 = 2.5, A+ = 4.5: A+ wins, a = 4; var+- = 0.5, SE = sqrt(0.25+0.25).
    "plus_wins": [-1, -1, 0, 0, 1, 1],
    "zero_best": [-1, -1, 1, 1, 0, 0],         # A- 0.5, A+ 2.5, A0 4.5: no move
    "tie_plus_minus": [0, 0, 1, -1, -1, 1],    # A0 0.5, A+ = A- = 3.5: no move
    "tie_plus_zero": [-1, -1, 1, 0, 0, 1],     # A- 0.5, A+ = A0 = 3.5: no move (needs >)
    "plus_empty": [0, 0, 0, 0, -1, -1],        # A+ empty (-inf), A0 1.5, A- 4.5: A- wins
    "all_zero": [0, 0, 0, 0, 0, 0],            # A+ and A- empty: no move, no nan
    "minus_wins": [1, 1, 0, 0, -1, -1],        # A+ 0.5, A0 2.5, A- 4.5: a = -4, SE = sqrt(0.5)
}
SIGNS = jnp.array(list(CASES.values()), jnp.int8).T  # [6, 7]
S = 1 / math.sqrt(2)  # Kohl & Stone: a = [4, 0, 0, 0, (one-sided: 0), 0, -4] / |.| = 4 sqrt(2)
EXPECTED = {
    "paper": [ETA, 0, 0, 0, -ETA, 0, -ETA],
    "kohl_stone": [ETA * S, 0, 0, 0, 0, 0, -ETA * S],
    "significant": [ETA, 0, 0, 0, 0, 0, -ETA],  # |a| = 4 > 2 SE = 1.41; plus_empty has SE = inf
}


@pytest.mark.parametrize("rule", sorted(EXPECTED))
def test_tell_each_rule_by_hand(rule):
    state, info = pg.tell(pg.init(jnp.zeros(7)), SIGNS, SCORES, _params(7), rule)
    np.testing.assert_allclose(info.step, EXPECTED[rule], atol=1e-7)
    np.testing.assert_allclose(state.theta, EXPECTED[rule], atol=1e-7)
    np.testing.assert_allclose(info.adjustment, [4, 0, 0, 0, -np.inf, 0, -4])
    se = np.asarray(info.averages.diff_se)
    np.testing.assert_allclose(se[[0, 6]], [math.sqrt(0.5)] * 2, rtol=1e-6)
    assert np.isinf(se[4]) and np.isinf(se[5])
    assert np.all(np.isfinite(info.step))


def test_kohl_stone_step_has_total_length_eta():
    signs = jax.random.randint(jax.random.PRNGKey(5), (40, 30), -1, 2).astype(jnp.int8)
    scores = jax.random.normal(jax.random.PRNGKey(6), (40,))
    _, info = pg.tell(pg.init(jnp.zeros(30)), signs, scores, _params(30), "kohl_stone")
    assert float(jnp.linalg.norm(info.step)) == pytest.approx(ETA, rel=1e-5)


def test_significance_z_is_traced():
    # plus_wins and minus_wins have |a| = 4 and SE = 0.7071: they move for z = 5 (3.54 < 4) but
    # not for z = 6 (4.24 > 4); one compiled program for both z (vmap over the params).
    params = jax.vmap(lambda z: _params(7, z=z))(jnp.array([5.0, 6.0]))
    tell = jax.vmap(lambda p: pg.tell(pg.init(jnp.zeros(7)), SIGNS, SCORES, p, "significant")[1].step)
    steps = np.asarray(jax.jit(tell)(params))
    np.testing.assert_allclose(steps[0], [ETA, 0, 0, 0, 0, 0, -ETA], atol=1e-7)
    np.testing.assert_array_equal(steps[1], np.zeros(7))


def test_eta_is_traced():
    params = jax.vmap(lambda eta: _params(7, eta=eta))(jnp.array([0.01, 0.02]))
    tell = jax.vmap(lambda p: pg.tell(pg.init(jnp.zeros(7)), SIGNS, SCORES, p, "paper")[1].step)
    steps = np.asarray(jax.jit(tell)(params))
    np.testing.assert_allclose(steps[:, 0], [0.01, 0.02], rtol=1e-6)
    np.testing.assert_allclose(steps[:, 6], [-0.01, -0.02], rtol=1e-6)


def test_tell_clips_at_the_joint_limits_and_reports_the_applied_step():
    # plus_wins starts at the upper limit 1.0 (cannot move up), minus_wins 0.02 above the lower
    # limit -1.0 (moves -0.02 instead of -eta = -0.05); plus_empty moves -eta freely.
    theta = jnp.array([1.0, 0, 0, 0, 0, 0, -0.98], jnp.float32)
    state, info = pg.tell(pg.init(theta), SIGNS, SCORES, _params(7), "paper")
    np.testing.assert_allclose(state.theta, [1.0, 0, 0, 0, -ETA, 0, -1.0], atol=1e-6)
    np.testing.assert_allclose(info.step, [0, 0, 0, 0, -ETA, 0, -0.02], atol=1e-6)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_scores_count_as_broken(bad):
    # signs [+, +, 0, -], scores [bad, 5, 1, 0]. With bad = BROKEN_SCORE = -1e6:
    # A+ = (-1e6 + 5)/2, A0 = 1, A- = 0: A0 is best, no move (an inf taken at face value would
    # make A+ win).
    signs = jnp.array([[1], [1], [0], [-1]], jnp.int8)
    scores = jnp.array([bad, 5.0, 1.0, 0.0], jnp.float32)
    state, info = pg.tell(pg.init(jnp.zeros(1)), signs, scores, _params(1), "paper")
    np.testing.assert_allclose(info.averages.plus, [(pg.BROKEN_SCORE + 5.0) / 2])
    np.testing.assert_array_equal(state.theta, [0.0])


def test_unknown_rule_is_a_config_error():
    from mjx_imitation.errors import ConfigError

    with pytest.raises(ConfigError, match=r"step_rule: expected one of 'paper', 'kohl_stone', "
                                          r"'significant', got 'normalised'"):
        pg.tell(pg.init(jnp.zeros(7)), SIGNS, SCORES, _params(7), "normalised")


# --- E_L (Eq. 11) and E_M (Eq. 12) ------------------------------------------------------------

def _results(distance, fell, similarity):
    n = len(distance)
    zeros = {name: jnp.zeros(n) for name in evaluation.TrialResult._fields}
    zeros["similarities"] = {"posture": jnp.zeros(n), "motion": jnp.zeros(n)}
    return evaluation.TrialResult(**zeros)._replace(
        distance=jnp.asarray(distance, jnp.float32), fell=jnp.asarray(fell),
        similarity=jnp.asarray(similarity, jnp.float32))


EVAL_PARAMS = evaluation.EvaluationParams(
    distance_scale_m=jnp.float32(0.16), fall_penalty=jnp.float32(1.0), fall_penalty_m=jnp.float32(0.16))


def test_learning_evaluation_by_hand():
    # w_S = 0.25, w_D = 0.75: E_L = 0.25 S + 0.75 D / 0.16 - P_L.
    #   D = 0.32, S = 0.9, upright: 0.225 + 1.5 = 1.725; fell: 1.725 - 1 = 0.725.
    #   D = 0, S = 0.5, fell: 0.125 - 1 = -0.875.
    results = _results([0.32, 0.32, 0.0], [False, True, True], [0.9, 0.9, 0.5])
    e_l = evaluation.learning_evaluation(results, 0.25, EVAL_PARAMS)
    np.testing.assert_allclose(e_l, [1.725, 0.725, -0.875], rtol=1e-6)
    # w_S = 1: E_L = S - P_L; w_S = 0: E_L = D / 0.16 - P_L.
    np.testing.assert_allclose(evaluation.learning_evaluation(results, 1.0, EVAL_PARAMS), [0.9, -0.1, -0.5],
                               rtol=1e-6)
    np.testing.assert_allclose(evaluation.learning_evaluation(results, 0.0, EVAL_PARAMS), [2.0, 1.0, -1.0],
                               rtol=1e-6)


def test_motion_evaluation_by_hand():
    # E_M = D - P_M (m): 0.32; 0.32 - 0.16 = 0.16; 0 - 0.16 = -0.16. S_m plays no part.
    results = _results([0.32, 0.32, 0.0], [False, True, True], [0.9, 0.1, 0.5])
    np.testing.assert_allclose(evaluation.motion_evaluation(results, EVAL_PARAMS), [0.32, 0.16, -0.16],
                               rtol=1e-6, atol=1e-7)
