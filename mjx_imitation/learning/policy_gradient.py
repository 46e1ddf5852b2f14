"""Kohl & Stone's policy gradient on via-point parameters (paper Sec. 4.1, Eqs. 8-10).

An ask/tell pair of pure functions over a small state, like optax's (init, update) and evosax's
ask/tell:

  * :func:`ask` draws M perturbed parameter vectors: every parameter theta_k^j gets +eps_k^j, 0 or
    -eps_k^j at random (Eq. 9), each with probability 1/3, then clipped to the joint limits so
    every perturbed set is playable (Eq. 8);
  * :func:`averages` forms for each parameter the averages A+ (over the policies that had +eps
    for it), A0 and A-, the group sizes and the standard error of A+ - A-;
  * :func:`tell` turns them into the adjustment vector (:func:`adjustment`), hands it to the
    configured step rule (an optax transformation, :mod:`mjx_imitation.learning.step_rules`: Eq. 10
    itself, Kohl & Stone's fixed-length step, or Eq. 10 where the difference is significant),
    adds the step and clips to the joint limits. Eq. 10:
        theta += eta  if A+ > A0 and A+ > A-
        theta -= eta  if A- > A0 and A- > A+
        unchanged     otherwise (ties included).
    An empty group (no policy drew that perturbation) counts as worse than any value, so it never
    wins.

Parameters are a flat vector theta [P] (radians); the trainer maps them to via-point angles.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_imitation.learning import step_rules

# A trial whose evaluation is not finite scores this (finite, so group means stay finite).
BROKEN_SCORE = -1e6


class KohlStoneState(NamedTuple):
    """theta: [P] current parameters (rad)."""

    theta: jax.Array


class KohlStoneParams(NamedTuple):
    """Traced hyperparameters (scalars, or per-run under vmap).

    epsilon: perturbation (rad), scalar or [P]. eta: step size (rad), scalar. lower, upper: joint
    limits [P] (rad). significance_z: z of the ``significant`` rule (standard errors).
    """

    epsilon: jax.Array
    eta: jax.Array
    lower: jax.Array
    upper: jax.Array
    significance_z: jax.Array = 2.0


class Averages(NamedTuple):
    """Per parameter [P]: the group means A+, A0, A- (-inf where a group was empty), the group
    sizes count_plus, count_zero, count_minus (int32, summing to M), and diff_se, the standard
    error of A+ - A-: sqrt(var+/n+ + var-/n-) with the groups' sample variances (ddof 1), in the
    scores' units; inf where n+ or n- is below 2 (no estimate: ``significant`` never moves it;
    average it over finite entries only)."""

    plus: jax.Array
    zero: jax.Array
    minus: jax.Array
    count_plus: jax.Array
    count_zero: jax.Array
    count_minus: jax.Array
    diff_se: jax.Array


class TellInfo(NamedTuple):
    """What one tell saw and did, per parameter [P].

    averages: the Averages. adjustment: a = A+ - A- where A0 is not the best, else 0 (+-inf where
    the losing side's group was empty). step: theta_new - theta (rad), the step actually applied
    after clipping to the joint limits.
    """

    averages: Averages
    adjustment: jax.Array
    step: jax.Array


def init(theta) -> KohlStoneState:
    return KohlStoneState(theta=jnp.asarray(theta))


def ask(key, state: KohlStoneState, params: KohlStoneParams, num_policies: int):
    """M perturbed parameter vectors (Eqs. 8-9).

    Returns:
      (candidates [M, P] rad, clipped to [lower, upper]; signs [M, P] int8 in {-1, 0, +1}).
    """
    signs = jax.random.randint(key, (num_policies,) + state.theta.shape, -1, 2).astype(jnp.int8)
    candidates = state.theta + signs.astype(state.theta.dtype) * params.epsilon
    return jnp.clip(candidates, params.lower, params.upper), signs


def averages(signs, scores) -> Averages:
    """Group statistics [P] from signs [M, P] and finite scores [M] (see :class:`Averages`)."""
    scores = scores[:, None]

    def group(value):
        member = signs == value
        count = jnp.sum(member, axis=0, dtype=jnp.int32)
        mean = jnp.sum(jnp.where(member, scores, 0.0), axis=0) / jnp.maximum(count, 1)
        # Two passes (mean, then squared deviations): E[x^2] - E[x]^2 cancels badly in float32.
        squares = jnp.sum(jnp.where(member, jnp.square(scores - mean), 0.0), axis=0)
        variance = squares / jnp.maximum(count - 1, 1)
        return jnp.where(count > 0, mean, -jnp.inf), count, variance

    plus, n_plus, var_plus = group(1)
    zero, n_zero, _ = group(0)
    minus, n_minus, var_minus = group(-1)
    both = (n_plus >= 2) & (n_minus >= 2)
    var_diff = var_plus / jnp.maximum(n_plus, 1) + var_minus / jnp.maximum(n_minus, 1)
    diff_se = jnp.where(both, jnp.sqrt(var_diff), jnp.inf)
    return Averages(plus, zero, minus, n_plus, n_zero, n_minus, diff_se)


def adjustment(avg: Averages):
    """Kohl & Stone's adjustment a [P]: A+ - A- where A+ or A- beats both others, 0 elsewhere.

    So sign(a) is Eq. 10's direction. Where the winner's opposite group is empty (-inf), a is
    +-inf; a tie with A0, or A+ = A-, gives 0 (no move).
    """
    up = (avg.plus > avg.zero) & (avg.plus > avg.minus)
    down = (avg.minus > avg.zero) & (avg.minus > avg.plus)
    # Where neither wins both may be -inf (their difference nan); `where` drops it.
    return jnp.where(up | down, avg.plus - avg.minus, 0.0)


def tell(state: KohlStoneState, signs, scores, params: KohlStoneParams, rule: str = "paper"):
    """One update from the evaluations scores [M] of the asked policies (signs [M, P]).

    Non-finite scores (a broken trial) count as BROKEN_SCORE, far below any real evaluation.
    rule: static, a name registered in step_rules.RULES. The step is the rule's ascent step, added to theta and
    clipped to [lower, upper].
    Returns: (new state, TellInfo).
    """
    tx = step_rules.by_name(rule, eta=params.eta, significance_z=params.significance_z)
    scores = jnp.where(jnp.isfinite(scores), scores, BROKEN_SCORE)
    avg = averages(signs, scores)
    a = adjustment(avg)
    proposed, _ = tx.update(a, tx.init(state.theta), state.theta, se=avg.diff_se)
    theta = jnp.clip(state.theta + proposed.astype(state.theta.dtype), params.lower, params.upper)
    info = TellInfo(averages=avg, adjustment=a, step=theta - state.theta)
    return KohlStoneState(theta=theta), info
