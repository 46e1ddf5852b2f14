"""Step rules of the policy gradient: optax transformations from the adjustment vector to a step.

:func:`mjx_imitation.learning.policy_gradient.tell` forms, for every parameter k, the averages
A+, A0 and A- of the evaluations (paper Sec. 4.1) and from them the adjustment vector a [P] (Kohl
& Stone 2004, "Policy gradient reinforcement learning for fast quadrupedal locomotion", ICRA,
Sec. IV):

    a_k = A+ - A-   where A0 is not the best of the three averages (strictly below A+ or A-),
    a_k = 0         where it is (ties with A0 included).

An empty group's average is -inf (it never wins), so where exactly one of A+ and A- is empty and
the other beats A0, a_k is +-inf. A step rule is an ``optax.GradientTransformation`` that maps a
to the step added to theta (radians). Unlike optax's descent convention (updates are
``-lr * grad``), the step here is ASCENT: ``theta + step`` climbs the evaluation. Every piece is
stateless (``optax.EmptyState``) and works on any pytree; eta and z may be traced (per-run arrays
under vmap). A new rule is a chain of these pieces (and optax's own, for example
``optax.scale``). :data:`RULES` is the registry of the named rules (``learning.step_rule``), each a
:class:`StepRule` whose ``build(eta=..., significance_z=...)`` returns its chain; :func:`by_name`
builds the configured one. Packaged:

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

A new rule is a :class:`StepRule` given to ``RULES.register`` (or ``RULES.registered`` in a
``with`` block); the config accepts its name from then on.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp
import optax

from mjx_imitation.errors import ConfigError
from mjx_imitation.registry import Registry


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


@dataclasses.dataclass(frozen=True)
class StepRule:
    """One named step rule.

    name: the config value (``learning.step_rule``).
    build: ``build(*, eta, significance_z) -> optax.GradientTransformationExtraArgs``; eta (rad)
      and significance_z may be traced; the update is called as ``update(a, state, params, se=se)``.
    summary: what it does, for the config help.
    """

    name: str
    build: Callable
    summary: str


def _paper(*, eta, significance_z):
    del significance_z
    return optax.chain(sign(), optax.scale(eta))


def _kohl_stone(*, eta, significance_z):
    del significance_z
    return optax.chain(zero_nonfinite(), unit_norm(), optax.scale(eta))


def _significant(*, eta, significance_z):
    return optax.chain(mask_insignificant(significance_z), sign(), optax.scale(eta))


RULES: Registry[StepRule] = Registry("step rule", (
    StepRule("paper", _paper, "Eq. 10: each parameter moves +-eta toward the side whose average beats "
                              "both others"),
    StepRule("kohl_stone", _kohl_stone, "Kohl & Stone 2004: the adjustment vector A+ - A-, 0 where A0 is "
                                        "best, scaled to the fixed total length eta"),
    StepRule("significant", _significant, "Eq. 10's +-eta, only where |A+ - A-| exceeds significance_z "
                                          "standard errors"),
))


def names() -> tuple[str, ...]:
    """The registered rules' names, in registration order."""
    return RULES.names()


def unknown_message(name) -> str:
    """The one-line error for a rule name that is not registered."""
    return f"step_rule: expected one of {', '.join(map(repr, names()))}, got {name!r}"


def choices_text() -> str:
    """The rules for a help text: '"paper" (...), "kohl_stone" (...) or "significant" (...)'."""
    parts = [f'"{r.name}" ({r.summary})' for r in RULES]
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " or " + parts[-1]


def by_name(name: str, *, eta, significance_z=2.0) -> optax.GradientTransformationExtraArgs:
    """The registered rule ``name`` (see the module docstring) as one optax chain.

    eta: step size (rad), scalar, may be traced. significance_z: z of ``significant`` (ignored by
    the others). Call the result's update as ``update(a, state, params, se=se)``; ``se`` is the
    standard error of A+ - A- (only ``significant`` reads it). ``name`` is static.
    """
    rule = RULES.get(name) if isinstance(name, str) else None
    if rule is None:
        raise ConfigError(unknown_message(name))
    return rule.build(eta=eta, significance_z=significance_z)
