"""One trial and its evaluations (paper Sec. 4.2): D, falls, S_m, E_L (Eq. 11) and E_M (Eq. 12).

A trial plays a via-point set for the configured walking steps from the stock pose (one MJX
rollout) and reduces its per-step trajectory to a :class:`TrialResult`. Pure functions on one
example; the trainer vmaps them.

S_m, two choices the paper leaves open (``config.EvaluationConfig``):

* **Which frames** (``similarity_frames``). The paper averages Eq. 2 over the trial. Taken over
  every control step (``"all"``, the paper-literal reading), the frames after a fall, where a lying
  robot scores about 0.01, dominate S_m's spread between trials: S_m then counts the fall a second
  time, beside P_L, and w_S mostly rescales the fall penalty. ``"before_fall"`` (the default)
  averages over the steps before the fall only, so a fall is priced once, by P_L.
* **What is compared** (``similarity``). ``"posture"`` is Eq. 2: the mean of h_i . r_i. It is
  dominated by the mean posture (the stock walk's 0.949 is 0.939 mean-posture term), so it hardly
  sees the motion. ``"motion"`` (beyond the paper) compares the oscillating part: with
  h~_i(t) = h_i(t) - mean_t h_i and r~_i(t) = r_i(t) - mean_t r_i over the counted frames,

      S_motion = 1 - sum_t sum_i |h~_i(t) - r~_i(t)|^2 / sum_t sum_i |h~_i(t)|^2,

  the fraction of the demonstrated motion's variance the robot reproduces at the same phase (the
  target is already time-warped by Eq. 4, ``demonstration.target_sequence``). It is 1 for the
  demonstrated motion, 0 for a robot holding any fixed posture, and below 0 for a motion that
  moves the wrong way; both amplitude and phase count.

Every kind registered in :data:`mjx_imitation.similarity.KINDS` (``posture``, ``motion`` and any a
user registers) is measured (``TrialResult.similarities``); ``similarity`` is the configured one,
the S_m that enters E_L.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_imitation import rollout
from mjx_imitation.similarity import kinds as similarity_kinds
from mjx_imitation.similarity.kinds import motion_similarity, posture_similarity  # noqa: F401 (re-exported)

SIMILARITY_FRAMES = ("before_fall", "all")
FALL_TERMS = ("binary", "graded")


class TrialResult(NamedTuple):
    """What one trial measured (scalars).

    distance: D, metres walked forward along the starting heading, at the end of the trial or at
      the moment of the fall (sliding after a fall does not count).
    fell: whether the robot fell (robot.fallen, latched).
    fall_time: seconds from the start to the fall; the trial length when it did not fall.
    similarity: S_m of the configured kind over the configured frames (what E_L uses).
    similarities: {kind name: S_m of that kind over the configured frames}, every registered
      kind (similarity.KINDS) in registration order (dimensionless, <= 1).
    upright_fraction: fall_time over the trial's length (1 when it did not fall).
    """

    distance: jax.Array
    fell: jax.Array
    fall_time: jax.Array
    similarity: jax.Array
    similarities: dict
    upright_fraction: jax.Array


class EvaluationParams(NamedTuple):
    """Traced evaluation constants (see config.EvaluationConfig): scalars or per-run arrays.

    graded_fall: 1.0 for the graded fall term of E_L (:func:`fall_term`), 0.0 for the binary one.
    """

    distance_scale_m: jax.Array
    fall_penalty: jax.Array
    fall_penalty_m: jax.Array
    graded_fall: jax.Array = 0.0


def summarize_trial(traj: rollout.Trajectory, target_phi, control_dt: float,
                    kind: str = "posture", frames: str = "before_fall", kinds=None) -> TrialResult:
    """Reduce a trajectory ([T] leading axis) to a TrialResult, with target_phi [T, 11, 3].

    kind, frames: static choices of S_m (module docstring). kinds: the kinds to measure, a
    registry or a sequence of SimilarityKind (default: similarity.KINDS as it is now).
    """
    measured_kinds = similarity_kinds.kinds_of(kinds)
    names = tuple(k.name for k in measured_kinds)
    if kind not in names:
        raise ValueError(f"kind must be one of {names}, got {kind!r}")
    if frames not in SIMILARITY_FRAMES:
        raise ValueError(f"frames must be one of {SIMILARITY_FRAMES}, got {frames!r}")
    num_steps = traj.fell.shape[0]
    fell = traj.fell[-1]
    first_fall = jnp.argmax(traj.fell)  # 0 when it never fell; guarded by `fell`
    end = jnp.where(fell, first_fall, num_steps - 1)
    distance = traj.distance[end]
    fall_time = jnp.where(fell, (first_fall + 1) * control_dt, num_steps * control_dt)
    dtype = traj.link_postures.dtype
    if frames == "all":
        weights = jnp.ones((num_steps,), dtype)
    else:  # the steps before the first fallen one (the latch is monotone)
        weights = jnp.logical_not(traj.fell).astype(dtype)
    measured = {k.name: k.fn(traj.link_postures, target_phi, weights) for k in measured_kinds}
    upright = fall_time / (num_steps * control_dt)
    return TrialResult(distance, fell, fall_time, measured[kind], measured, upright)


def trial(mx, statics, viaset, spec: rollout.RolloutSpec, target_phi,
          kind: str = "posture", frames: str = "before_fall", kinds=None) -> TrialResult:
    """Play one via-point set (MJX) and evaluate it. Pure; vmap over via-point sets."""
    traj = rollout.rollout(mx, statics, viaset, spec)
    return summarize_trial(traj, target_phi, spec.control_dt, kind, frames, kinds)


def fall_term(result: TrialResult, params: EvaluationParams):
    """What a fall costs in E_L, as a fraction of P_L: 0 without a fall; with one, 1 (``binary``,
    the paper's) or 1 - upright_fraction / 2 (``graded``: a fall at the start costs P_L, one at the
    very end P_L / 2), so that falling later is better than falling sooner and a learner whose
    other terms are constant (a control at w_S = 1, w_D = 0) still ranks its trials."""
    graded = 1.0 - 0.5 * result.upright_fraction
    return jnp.where(result.fell, jnp.where(params.graded_fall > 0, graded, 1.0), 0.0)


def learning_evaluation(result: TrialResult, w_s, params: EvaluationParams, w_d=None):
    """E_L = w_S S_m + w_D D / distance_scale - P_L x fall_term (Eq. 11); w_D = 1 - w_S unless
    given. With the binary fall term (the default) this is the paper's Eq. 11.

    w_d is given apart only for the fall-penalty controls of the sweep (``sweep.Runs``), which
    drop the similarity term but keep the distance weight of their w_S.
    """
    w_d = 1.0 - w_s if w_d is None else w_d
    penalty = params.fall_penalty * fall_term(result, params)
    return w_s * result.similarity + w_d * result.distance / params.distance_scale_m - penalty


def motion_evaluation(result: TrialResult, params: EvaluationParams):
    """E_M = D - P_M (Eq. 12), metres: the walk's own quality, without the similarity."""
    return result.distance - jnp.where(result.fell, params.fall_penalty_m, 0.0)
