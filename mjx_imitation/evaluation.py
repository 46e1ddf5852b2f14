"""One trial and its evaluations (paper Sec. 4.2): D, falls, S_m, E_L (Eq. 11) and E_M (Eq. 12).

A trial plays a via-point set for the configured walking steps from the stock pose (one MJX
rollout) and reduces its per-step trajectory to a :class:`TrialResult`. Pure functions on one
example; the trainer vmaps them.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_imitation import rollout, similarity


class TrialResult(NamedTuple):
    """What one trial measured (scalars).

    distance: D, metres walked forward along the starting heading, at the end of the trial or at
      the moment of the fall (sliding after a fall does not count).
    fell: whether the robot fell (robot.fallen, latched).
    fall_time: seconds from the start to the fall; the trial length when it did not fall.
    similarity: S_m, Eq. 2 between the robot's link postures at every control step and the
      demonstrated cycle read at the robot's phase (demonstration.target_sequence).
    """

    distance: jax.Array
    fell: jax.Array
    fall_time: jax.Array
    similarity: jax.Array


class EvaluationParams(NamedTuple):
    """Traced evaluation constants (see config.EvaluationConfig): scalars or per-run arrays."""

    distance_scale_m: jax.Array
    fall_penalty: jax.Array
    fall_penalty_m: jax.Array


def summarize_trial(traj: rollout.Trajectory, target_phi, control_dt: float) -> TrialResult:
    """Reduce a trajectory ([T] leading axis) to a TrialResult, with target_phi [T, 11, 3]."""
    num_steps = traj.fell.shape[0]
    fell = traj.fell[-1]
    first_fall = jnp.argmax(traj.fell)  # 0 when it never fell; guarded by `fell`
    end = jnp.where(fell, first_fall, num_steps - 1)
    distance = traj.distance[end]
    fall_time = jnp.where(fell, (first_fall + 1) * control_dt, num_steps * control_dt)
    s_m = similarity.similarity(traj.link_postures, target_phi)
    return TrialResult(distance, fell, fall_time, s_m)


def trial(mx, statics, viaset, spec: rollout.RolloutSpec, target_phi) -> TrialResult:
    """Play one via-point set (MJX) and evaluate it. Pure; vmap over via-point sets."""
    traj = rollout.rollout(mx, statics, viaset, spec)
    return summarize_trial(traj, target_phi, spec.control_dt)


def learning_evaluation(result: TrialResult, w_s, params: EvaluationParams):
    """E_L = w_S S_m + w_D D / distance_scale - P_L (Eq. 11), with w_D = 1 - w_S."""
    w_d = 1.0 - w_s
    penalty = jnp.where(result.fell, params.fall_penalty, 0.0)
    return w_s * result.similarity + w_d * result.distance / params.distance_scale_m - penalty


def motion_evaluation(result: TrialResult, params: EvaluationParams):
    """E_M = D - P_M (Eq. 12), metres: the walk's own quality, without the similarity."""
    return result.distance - jnp.where(result.fell, params.fall_penalty_m, 0.0)
