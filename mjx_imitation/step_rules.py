"""Step rules of the policy gradient: optax transformations from the adjustment vector to a step.

:func:`mjx_imitation.policy_gradient.tell` forms, for every parameter k, the averages A+, A0 and
A- of the evaluations (paper Sec. 4.1) and from them the adjustment vector a [P] (Kohl & Stone
2004, "Policy gradient reinforcement learning for fast quadrupedal locomotion", ICRA, Sec. IV):

    a_k = A+ - A-   where A0 is not the best of the three averages (strictly below A+ or A-),
    a_k = 0         where it is (ties with A0 included).

An empty group's average is -inf (it never wins), so where exactly one of A+ and A- is empty and
the other beats A0, a_k is +-inf. A step rule is an ``optax.GradientTransformation`` that maps a
to the step added to theta (radians). Unlike optax's descent convention (updates are
``-lr * grad``), the step here is ASCENT: ``theta + step`` climbs the evaluation. Every piece is
stateless (``optax.EmptyState``) and works on any pytree; eta and z may be traced (per-run arrays
under vmap). A new rule is a chain of these pieces (and optax's own, for example
``optax.scale``); :func:`by_name` builds the configured ones (``learning.step_rule``):

  * ``paper``: Eq. 10 literally. chain(sign, scale(eta)): +eta where A+ beats A0 and A-, -eta
    where A- beats A0 and A+, 0 otherwise. Every parameter with a winner moves by eta, however
    small its A+ - A- is next to the noise, so parameters that do not affect the evaluation take a
    random walk of +-eta (two thirds of them move at every update).
  * ``kohl_stone``: Kohl & Stone's own normalisation. chain(zero_nonfinite, unit_norm,
    scale(eta)): the adjustment vector scaled to the fixed total length eta (|step|_2 = eta), 0
    when a = 0. A one-sided a_k (an empty A+ or A- group) has no measured difference and is 0.
  * ``significant``: chain(mask_insignificant(z), sign, scale(eta)): Eq. 10's +-eta step, taken
    only where |A+ - A-| > z SE(A+ - A-), with SE^2 = var+/n+ + var-/n- from the groups' sample
    variances (``Averages.diff_se``; SE = inf where a group has fewer than 2 trials, so that
    parameter never moves). Where it moves it moves as far as ``paper``; a parameter whose
    difference is within its noise stays. (A Kohl & Stone step over the significant entries
    only would be chain(mask_insignificant(z), zero_nonfinite(), unit_norm(), scale(eta)).)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from mjx_imitation.errors import ConfigError

NAMES = ("paper", "kohl_stone", "significant")


def _stateless(update_leaf) -> optax.GradientTransformation:
    """An EmptyState transformation applying ``update_leaf`` to every leaf of the updates."""

    def update_fn(updates, state, params=None):
        del params
        return jax.tree.map(update_leaf, updates), state

    return optax.GradientTransformation(lambda params: optax.EmptyState(), update_fn)


def sign() -> optax.GradientTransformation:
    """a -> sign(a) in {-1, 0, +1} (+-inf included): the direction of Eq. 10."""
    return _stateless(jnp.sign)


def zero_nonfinite() -> optax.GradientTransformation:
    """a -> a where finite, 0 elsewhere (a one-sided adjustment has no measured size)."""
    return _stateless(lambda a: jnp.where(jnp.isfinite(a), a, 0.0))


def unit_norm() -> optax.GradientTransformation:
    """a -> a / |a|_2 (global norm over the pytree), 0 when a = 0. Needs finite a."""

    def update_fn(updates, state, params=None):
        del params
        norm = jnp.sqrt(sum(jnp.sum(jnp.square(a)) for a in jax.tree.leaves(updates)))
        inverse = jnp.where(norm > 0, 1.0 / jnp.where(norm > 0, norm, 1.0), 0.0)
        return jax.tree.map(lambda a: a * inverse.astype(a.dtype), updates), state

    return optax.GradientTransformation(lambda params: optax.EmptyState(), update_fn)


def mask_insignificant(z) -> optax.GradientTransformationExtraArgs:
    """a -> a where |a| > z * se, 0 elsewhere; ``se`` (same structure as a) is an extra argument.

    z: scalar (may be traced), how many standard errors the difference must exceed. se = inf
    (too few trials to estimate it) never passes, whatever z (z = 0 included: 0 * inf is nan and
    the comparison is false).
    """

    def update_fn(updates, state, params=None, *, se):
        del params
        keep = lambda a, s: jnp.where(jnp.abs(a) > z * s, a, jnp.zeros_like(a))
        return jax.tree.map(keep, updates, se), state

    return optax.GradientTransformationExtraArgs(lambda params: optax.EmptyState(), update_fn)


def by_name(name: str, *, eta, significance_z=2.0) -> optax.GradientTransformationExtraArgs:
    """The configured rule (see the module docstring) as one optax chain.

    eta: step size (rad), scalar, may be traced. significance_z: z of ``significant`` (ignored by
    the others). Call the result's update as ``update(a, state, params, se=se)``; ``se`` is the
    standard error of A+ - A- (only ``significant`` reads it). ``name`` is static.
    """
    if name == "paper":
        return optax.chain(sign(), optax.scale(eta))
    if name == "kohl_stone":
        return optax.chain(zero_nonfinite(), unit_norm(), optax.scale(eta))
    if name == "significant":
        return optax.chain(mask_insignificant(significance_z), sign(), optax.scale(eta))
    raise ConfigError(f"step_rule: expected one of {', '.join(map(repr, NAMES))}, got {name!r}")
