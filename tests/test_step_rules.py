"""The step rules as optax transformations: each piece on hand values, the chains, the config keys,
and the rules climbing a noisy synthetic objective with a known optimum (CPU, a few seconds)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mjx_imitation import config
from mjx_imitation.errors import ConfigError
from mjx_imitation.learning import policy_gradient as pg, step_rules

INF = np.inf


def _apply(tx, a, **extra):
    step, state = tx.update(a, tx.init(a), a, **extra)
    return np.asarray(step) if not isinstance(step, dict) else step, state


# --- the pieces -------------------------------------------------------------------------------

def test_sign():
    step, state = _apply(step_rules.sign(), jnp.array([-3.0, 0.0, 0.5, INF, -INF]))
    np.testing.assert_array_equal(step, [-1, 0, 1, 1, -1])
    assert isinstance(state, optax.EmptyState)


def test_zero_nonfinite():
    step, _ = _apply(step_rules.zero_nonfinite(), jnp.array([-3.0, INF, 0.5, -INF, np.nan]))
    np.testing.assert_array_equal(step, [-3.0, 0.0, 0.5, 0.0, 0.0])


def test_unit_norm_vector_zero_and_pytree():
    step, _ = _apply(step_rules.unit_norm(), jnp.array([3.0, -4.0]))
    np.testing.assert_allclose(step, [0.6, -0.8], rtol=1e-6)
    step, _ = _apply(step_rules.unit_norm(), jnp.zeros(3))
    np.testing.assert_array_equal(step, np.zeros(3))  # 0, not nan
    # The norm is global over the pytree: |(3, 4)| = 5 across two leaves.
    tx = step_rules.unit_norm()
    step, _ = tx.update({"a": jnp.array([3.0]), "b": jnp.array([4.0])}, tx.init(None))
    np.testing.assert_allclose(step["a"], [0.6], rtol=1e-6)
    np.testing.assert_allclose(step["b"], [0.8], rtol=1e-6)


def test_mask_insignificant():
    # |a| > z se, z = 2: 3 > 2 passes, 1.9 < 2 does not, 2 = 2 does not (strict), inf se never.
    a = jnp.array([3.0, -1.9, 2.0, 5.0, INF])
    se = jnp.array([1.0, 1.0, 1.0, INF, INF])
    step, _ = _apply(step_rules.mask_insignificant(2.0), a, se=se)
    np.testing.assert_array_equal(step, [3.0, 0.0, 0.0, 0.0, 0.0])
    # z = 0 passes every nonzero a with a finite se, never an infinite se (0 * inf is nan).
    step, _ = _apply(step_rules.mask_insignificant(0.0), a, se=se)
    np.testing.assert_array_equal(step, np.float32([3.0, -1.9, 2.0, 0.0, 0.0]))


# --- the chains --------------------------------------------------------------------------------

# a = [4, 0, -inf (A+ empty, A- wins), -1, 0.5] with SE = [1, 1, inf, 1, 0.1]; eta = 0.1.
A = jnp.array([4.0, 0.0, -INF, -1.0, 0.5])
SE = jnp.array([1.0, 1.0, INF, 1.0, 0.1])
NORM = math.sqrt(16 + 1 + 0.25)  # Kohl & Stone: the one-sided entry has no size


@pytest.mark.parametrize("name,expected", [
    ("paper", [0.1, 0.0, -0.1, -0.1, 0.1]),                       # sign(a) eta: ascent
    ("kohl_stone", [0.4 / NORM, 0.0, 0.0, -0.1 / NORM, 0.05 / NORM]),
    ("significant", [0.1, 0.0, 0.0, 0.0, 0.1]),                   # 4 > 2, 1 < 2, 0.5 > 0.2
])
def test_rules_by_hand(name, expected):
    tx = step_rules.by_name(name, eta=0.1, significance_z=2.0)
    step, _ = tx.update(A, tx.init(A), A, se=SE)
    np.testing.assert_allclose(step, expected, rtol=1e-6)


def test_rules_trace_eta_and_z_under_jit_and_vmap():
    def step(eta, z):
        tx = step_rules.by_name("significant", eta=eta, significance_z=z)
        return tx.update(A, tx.init(A), A, se=SE)[0]

    steps = jax.jit(jax.vmap(step))(jnp.array([0.1, 0.2]), jnp.array([2.0, 4.5]))
    np.testing.assert_allclose(steps, [[0.1, 0, 0, 0, 0.1], [0, 0, 0, 0, 0.2]], rtol=1e-6)


def test_unknown_rule():
    with pytest.raises(ConfigError, match=r"^step_rule: expected one of 'paper', 'kohl_stone', "
                                          r"'significant', got 'adam'$"):
        step_rules.by_name("adam", eta=0.1)


# --- the config keys ---------------------------------------------------------------------------

def test_config_step_rule_and_significance_z():
    cfg = config.load(None, ["learning.step_rule=significant", "learning.significance_z=3"])
    assert cfg.learning.step_rule == "significant" and cfg.learning.significance_z == 3.0
    assert config.load(None).learning.significance_z == 2.0
    with pytest.raises(ConfigError, match=r"^learning.step_rule: 'normalised' was removed \(it scaled "
                                          r"the step to eta \* sqrt\(P\)\); use 'kohl_stone'"):
        config.load(None, ["learning.step_rule=normalised"])
    with pytest.raises(ConfigError, match=r"^learning.step_rule: expected one of 'paper', "
                                          r"'kohl_stone', 'significant', got 'sgd'$"):
        config.load(None, ["learning.step_rule=sgd"])
    with pytest.raises(ConfigError, match=r"^learning.significance_z: must be a finite number >= 0, "
                                          r"got -1.0$"):
        config.load(None, ["learning.significance_z=-1"])


# --- a noisy synthetic objective ---------------------------------------------------------------

P_ACTIVE, P_NULL = 20, 20
P = P_ACTIVE + P_NULL
M, UPDATES, SEEDS = 100, 100, 4
EPSILON, ETA, SIGMA, TARGET = 0.1, 0.05, 0.5, 0.5
ACTIVE = np.arange(P) < P_ACTIVE


def _objective(theta):
    """f = -sum over the first 20 parameters of (theta_k - 0.5)^2; the last 20 do not enter it.
    Optimum 0 at theta_k = 0.5; f(0) = -20 * 0.25 = -5."""
    return -jnp.sum(jnp.where(ACTIVE, jnp.square(theta - TARGET), 0.0), axis=-1)


def _learn(key, rule):
    """UPDATES ask/tell updates from theta = 0, evaluations f + N(0, 0.5^2) noise.
    Returns (final theta [P], fraction of the null parameters that moved, per update [UPDATES])."""
    params = pg.KohlStoneParams(
        epsilon=jnp.float32(EPSILON), eta=jnp.float32(ETA), lower=jnp.full((P,), -10.0),
        upper=jnp.full((P,), 10.0), significance_z=jnp.float32(2.0))

    def update(state, key):
        ask_key, noise_key = jax.random.split(key)
        candidates, signs = pg.ask(ask_key, state, params, M)
        scores = _objective(candidates) + SIGMA * jax.random.normal(noise_key, (M,))
        state, info = pg.tell(state, signs, scores, params, rule)
        return state, jnp.mean(info.step[P_ACTIVE:] != 0)

    state, null_moved = jax.lax.scan(update, pg.init(jnp.zeros(P)), jax.random.split(key, UPDATES))
    return state.theta, null_moved


@pytest.fixture(scope="module")
def learned():
    """{rule: (theta [SEEDS, P], null_moved [SEEDS, UPDATES])}, all rules in one program (one
    compile: 4 s of CPU against 8 s for three)."""
    keys = jax.random.split(jax.random.PRNGKey(0), SEEDS)
    every_rule = jax.jit(lambda keys: {rule: jax.vmap(lambda k: _learn(k, rule))(keys)
                                       for rule in step_rules.names()})
    return jax.tree.map(np.asarray, every_rule(keys))


@pytest.mark.parametrize("rule", step_rules.names())
def test_every_rule_climbs_the_noisy_objective(learned, rule):
    """From f = -5, 100 updates (eta = 0.05, 4 seeds) reach, measured 2026-12-15: paper -0.156,
    kohl_stone -0.132, significant -0.151 (mean gain 4.84, 4.87, 4.85)."""
    theta, _ = learned[rule]
    gain = np.asarray(_objective(theta)) - (-5.0)
    assert np.all(gain > 4.0), gain  # each seed closes 80% of the gap to the optimum


def test_paper_rule_random_walks_parameters_without_signal(learned):
    """On the 20 parameters the objective ignores, Eq. 10 moves about 2/3 of them +-eta every update
    (measured 0.664: A+, A0 and A- are exchangeable, A0 is the best in 1/3 of the cases), so after
    100 updates they have drifted RMS 0.369 rad = 7.4 eta (a random walk: eta sqrt(2/3 100) = 0.41).
    The significant rule (z = 2) moves 0.045 of them per update (the two-sided 5% of a z test) and
    they drift RMS 0.120; Kohl & Stone's step moves every one a little (its length eta is shared by
    all 40 parameters): RMS 0.069."""
    rms = {rule: float(np.sqrt(np.mean(theta[:, ~ACTIVE] ** 2))) for rule, (theta, _) in learned.items()}
    moved = {rule: float(np.mean(m)) for rule, (_, m) in learned.items()}
    assert 0.6 < moved["paper"] < 0.73
    assert rms["paper"] > 5 * ETA
    assert moved["significant"] < 0.08
    assert rms["significant"] < 0.45 * rms["paper"]
    assert rms["kohl_stone"] < 0.45 * rms["paper"]
