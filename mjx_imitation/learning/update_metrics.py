"""What one learning update measures per run: :class:`UpdateMetrics`, its fields and their order.

The fields follow the registry of similarity kinds (:data:`mjx_imitation.similarity.KINDS`): every
registered kind adds ``<name>_similarity`` to the current via-points' own trial and
``trials_<name>_upright`` / ``trials_<name>_upright_std`` to the perturbed trials' fields, in
registration order. :func:`metric_fields` and :func:`trial_fields` give the names as the
registry stands when they are called; metrics.json, the checkpoints and the report follow them.
"""

from __future__ import annotations

import jax

from mjx_imitation.similarity import kinds as similarity_kinds


def trial_fields(kinds=None) -> tuple[str, ...]:
    """The fields of the current via-points' own trial (the "final" trial has these only):
    distance (m), similarity (S_m, the configured kind), one S per registered kind, e_m (m), e_l,
    fell (0/1). kinds: a registry or a sequence of SimilarityKind (default similarity.KINDS)."""
    measured = similarity_kinds.kinds_of(kinds)
    return ("distance", "similarity", *(k.field for k in measured), "e_m", "e_l", "fell")


def metric_fields(kinds=None) -> tuple[str, ...]:
    """Every field of :class:`UpdateMetrics`, in order (kinds as for :func:`trial_fields`)."""
    measured = similarity_kinds.kinds_of(kinds)
    upright = [name for k in measured for name in (k.upright_field, k.upright_field + "_std")]
    return (*trial_fields(measured), "trials_distance", "trials_similarity", "trials_e_m", "trials_e_l",
            "trials_falls", "cumulative_falls", "trials_fall_fraction", *upright,
            "moved_up", "moved_down", "stayed", "diff_se")


@jax.tree_util.register_pytree_node_class
class UpdateMetrics:
    """Per run [R] (or a scalar per field inside the vmapped update), for one update; read a field
    as an attribute (``metrics.distance``), list them with ``metrics._fields``.

    The current via-points' own trial (the via-points this update starts from, i.e. those
    checkpointed after the previous update): :func:`trial_fields`.
    Over the M perturbed trials: trials_distance, trials_similarity, trials_e_m, trials_e_l (means),
    trials_falls (count), cumulative_falls (count, all updates so far), trials_fall_fraction,
    per registered kind trials_<name>_upright (mean S over the non-fallen trials; NaN if all
    fell) and its standard deviation trials_<name>_upright_std.
    The step (Eq. 10): moved_up, moved_down, stayed (parameter counts), diff_se (mean over the
    parameters of the standard error of A+ - A-, E_L units).

    A pytree (jit, vmap and tree_map see one leaf per field, in field order).
    """

    __slots__ = ("_values",)

    def __init__(self, **values):
        object.__setattr__(self, "_values", dict(values))

    def __getattr__(self, name):
        try:
            return object.__getattribute__(self, "_values")[name]
        except KeyError:
            raise AttributeError(f"UpdateMetrics has no field {name!r}") from None

    def __setattr__(self, name, value):
        raise AttributeError("UpdateMetrics is immutable")

    @property
    def _fields(self) -> tuple[str, ...]:
        return tuple(self._values)

    def _asdict(self) -> dict:
        return dict(self._values)

    def tree_flatten(self):
        return tuple(self._values.values()), tuple(self._values)

    @classmethod
    def tree_unflatten(cls, fields, leaves):
        return cls(**dict(zip(fields, leaves)))

    def __repr__(self) -> str:
        return f"UpdateMetrics({', '.join(self._values)})"
