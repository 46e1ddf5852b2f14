"""Kohl & Stone's policy gradient on via-point parameters (paper Sec. 4.1, Eqs. 8-10).

An ask/tell pair of pure functions over a small state, like optax's (init, update) and evosax's
ask/tell:

  * :func:`ask` draws M perturbed parameter vectors: every parameter theta_k^j gets +eps_k^j, 0 or
    -eps_k^j at random (Eq. 9), each with probability 1/3, then clipped to the joint limits so
    every perturbed set is playable (Eq. 8);
  * :func:`tell` takes the M evaluations, forms for each parameter the averages A+ (over the
    policies that had +eps for it), A0 and A-, and moves it (Eq. 10):
        theta += eta  if A+ > A0 and A+ > A-
        theta -= eta  if A- > A0 and A- > A+
        unchanged     otherwise.
    An empty group (no policy drew that perturbation) counts as worse than any value, so it never
    wins. ``rule="normalised"`` is Kohl & Stone's original step: the adjustment vector
    a = A+ - A- (0 where A0 is the best) is scaled to length eta * sqrt(P).

Parameters are a flat vector theta [P] (radians); the trainer maps them to via-point angles.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


# A trial whose evaluation is not finite scores this (finite, so group means stay finite).
BROKEN_SCORE = -1e6


class KohlStoneState(NamedTuple):
    """theta: [P] current parameters (rad)."""

    theta: jax.Array


class KohlStoneParams(NamedTuple):
    """Traced hyperparameters (scalars or [P]): epsilon, eta (rad); lower, upper joint limits [P]."""

    epsilon: jax.Array
    eta: jax.Array
    lower: jax.Array
    upper: jax.Array


class Averages(NamedTuple):
    """A+, A0, A- per parameter [P]; -inf where a group was empty."""

    plus: jax.Array
    zero: jax.Array
    minus: jax.Array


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
    """A+, A0, A- [P] from signs [M, P] and scores [M] (means over each group)."""
    scores = scores[:, None]

    def group_mean(value):
        member = signs == value
        count = jnp.sum(member, axis=0)
        total = jnp.sum(jnp.where(member, scores, 0.0), axis=0)
        return jnp.where(count > 0, total / jnp.maximum(count, 1), -jnp.inf)

    return Averages(group_mean(1), group_mean(0), group_mean(-1))


def tell(state: KohlStoneState, signs, scores, params: KohlStoneParams, rule: str = "paper"):
    """One update from the evaluations of the asked policies (Eq. 10).

    Non-finite scores (a broken trial) count as BROKEN_SCORE, far below any real evaluation.
    Returns: (new state, Averages).
    """
    scores = jnp.where(jnp.isfinite(scores), scores, BROKEN_SCORE)
    avg = averages(signs, scores)
    up = (avg.plus > avg.zero) & (avg.plus > avg.minus)
    down = (avg.minus > avg.zero) & (avg.minus > avg.plus)
    if rule == "paper":
        step = jnp.where(up, params.eta, jnp.where(down, -params.eta, 0.0))
    elif rule == "normalised":
        finite = jnp.isfinite(avg.plus) & jnp.isfinite(avg.minus)
        adjust = jnp.where((up | down) & finite, avg.plus - avg.minus, 0.0)
        norm = jnp.linalg.norm(adjust)
        scale = jnp.sqrt(jnp.asarray(adjust.size, adjust.dtype))
        step = jnp.where(norm > 0, params.eta * scale * adjust / jnp.maximum(norm, 1e-30), 0.0)
    else:
        raise ValueError(f"rule must be 'paper' or 'normalised', got {rule!r}")
    theta = jnp.clip(state.theta + step, params.lower, params.upper)
    return KohlStoneState(theta=theta), avg
