"""The kinds of S_m a trial measures, by name: :data:`KINDS`, a registry of :class:`SimilarityKind`.

A kind compares a trial's robot link postures with the demonstration's at the same phase and
frames. Every registered kind is measured in every trial (``TrialResult.similarities``, the
metrics fields ``<name>_similarity``, ``trials_<name>_upright`` and ``trials_<name>_upright_std``,
the report's columns); ``evaluation.similarity`` names the one that enters E_L. Packaged:

* ``posture``: Eq. 2, the mean of h_i . r_i over the counted frames (:func:`posture_similarity`);
* ``motion``: the oscillating part of the postures, each sequence centred on its mean over the
  counted frames (:func:`motion_similarity`).

A new kind is a :class:`SimilarityKind` given to ``KINDS.register`` (or ``KINDS.registered`` in a
``with`` block); nothing else changes.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax.numpy as jnp

from mjx_imitation.registry import Registry
from mjx_imitation.similarity.common import masked_similarity


@dataclasses.dataclass(frozen=True)
class SimilarityKind:
    """One kind of S_m.

    name: the config value (``evaluation.similarity``) and the stem of its metrics fields.
    fn: ``fn(robot_phi, target_phi, weights) -> S``: robot_phi, target_phi [T, N, 3] unit link
      postures, weights [T] 0/1 (the counted frames); S a scalar (dimensionless, at most 1, finite
      also when no frame is counted). Pure jnp, so that it runs under jit and vmap.
    label: how the report names the kind ("posture, Eq. 2").
    column: the report's column heading for it ("S posture").
    summary: what it compares, for the config help ("Eq. 2").
    """

    name: str
    fn: Callable
    label: str
    column: str
    summary: str

    @property
    def field(self) -> str:
        """The metrics field of the current via-points' S of this kind."""
        return f"{self.name}_similarity"

    @property
    def upright_field(self) -> str:
        """The metrics field of the mean S of this kind over the non-fallen perturbed trials
        (``upright_field + "_std"``: their standard deviation)."""
        return f"trials_{self.name}_upright"


def posture_similarity(robot_phi, target_phi, weights):
    """Eq. 2 with frame weights [T] (0/1): mean over counted frames of (1/N) sum_i h_i . r_i.

    robot_phi, target_phi: [T, N, 3] unit link postures. 0 when no frame is counted (where Eq. 2
    gives NaN). Un-jitted, so an eager caller (imitation_bound) and a jitted one get the same
    function; under jit the two agree.
    """
    s = masked_similarity(target_phi, robot_phi, weights)
    return jnp.where(jnp.sum(weights) > 0, s, 0.0)


def motion_similarity(robot_phi, target_phi, weights):
    """1 - |h~ - r~|^2 / |h~|^2 over counted frames, each sequence centred on its own mean there.

    robot_phi, target_phi: [T, N, 3]; weights [T] (0/1). 0 when fewer than 2 frames are counted.
    """
    count = jnp.sum(weights)
    w = weights[:, None, None]

    def centred(phi):
        mean = jnp.sum(phi * w, axis=0) / jnp.maximum(count, 1.0)
        return (phi - mean) * w

    h, r = centred(target_phi), centred(robot_phi)
    human_var = jnp.sum(h * h)
    error = jnp.sum((h - r) ** 2)
    return jnp.where((count >= 2) & (human_var > 0), 1.0 - error / jnp.maximum(human_var, 1e-12), 0.0)


POSTURE = SimilarityKind("posture", posture_similarity, "posture, Eq. 2", "S posture", "Eq. 2")
MOTION = SimilarityKind(
    "motion", motion_similarity, "motion, centred postures", "S motion",
    "beyond the paper: the oscillating part of the postures, each sequence centred on its mean; "
    "evaluation.py")

KINDS: Registry[SimilarityKind] = Registry("similarity kind", (POSTURE, MOTION))


def kinds_of(kinds=None) -> tuple[SimilarityKind, ...]:
    """The kinds of a registry (default :data:`KINDS`), in registration order, as they are now."""
    return tuple(KINDS if kinds is None else kinds)


def label_of(name: str) -> str:
    """The report's name of a kind: its label, or the name itself when it is not registered."""
    kind = KINDS.get(name)
    return kind.label if kind is not None else name


def choices_text(kinds=None) -> str:
    """The kinds for a help text: '"posture" (Eq. 2) or "motion" (...)'."""
    parts = [f'"{k.name}" ({k.summary})' for k in kinds_of(kinds)]
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " or " + parts[-1]
