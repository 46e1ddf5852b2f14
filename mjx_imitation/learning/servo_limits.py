"""The servo's limits on a via-point curve, exactly, and the projection that learning keeps inside.

A via-point set's trajectory (Eqs. 5-7, :mod:`mjx_imitation.viapoints`) is, joint by joint, a chain
of cubic Hermite segments whose end velocities come from the velocity rule. A servo can follow it
only if, at every instant, the angle stays inside the joint's range and the angular velocity
inside the servo's speed limit (robot.SERVO_MAX_SPEED_RAD_S, 428.6 deg/s). Both are checked here
exactly, not on samples:

* on a segment the velocity is a quadratic in the local time s in [0, 1], so its largest |value|
  is at s = 0, s = 1 or the vertex;
* the angle is a cubic, so its extremes are at the ends or where the velocity is zero (the real
  roots of that quadratic inside (0, 1)).

With ``loop`` the segment from the last via-point to via-point 0 repeated at ``period`` (the seam)
is checked like any other.

The projection (:func:`project_toward`). For one joint, the curve is linear in its via-point
angles (the velocity rule is linear), so the set of angle vectors whose curve satisfies both limits
is convex. Given a feasible anchor a0 (the via-points learning stands on) and a proposal a (a
perturbed or stepped set), every point a0 + lam (a - a0) with lam in [0, lam*] is feasible: the
projection keeps the largest such lam, found by bisection, per joint. So a perturbation or a step
is shortened, joint by joint, exactly as much as the limits require, and a joint whose proposal is
feasible is left untouched. Learning asks and steps through it (sweep.make_learner), so every set
it plays or steps to is playable by construction, never by a penalty that E_L could outweigh.

Margins: the limits are applied with a margin (:data:`SPEED_MARGIN`, :data:`RANGE_MARGIN_RAD`) so
that a projected set stays inside them after float32 arithmetic and the export's rounding to 1e-6
degrees.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_imitation import robot, viapoints

SPEED_MARGIN = 1e-3  # the projection keeps |velocity| <= (1 - SPEED_MARGIN) x the servo's limit
RANGE_MARGIN_RAD = 1e-5  # ... and the angle at least this far inside the joint's range
BISECTION_STEPS = 24  # lam to 2^-24 of the proposal's length


class CurveExtremes(NamedTuple):
    """Per joint [J]: the largest |angular velocity| (rad/s) and the lowest and highest angle
    (rad) the curve reaches over its whole course (one cycle with the seam for a loop)."""

    max_speed: jax.Array
    min_angle: jax.Array
    max_angle: jax.Array


def _segments(times, angles, period, loop: bool, rule: str):
    """End data of every segment: t1, t2 [S] and a1, a2, v1, v2 [S, J]."""
    vel = viapoints.viapoint_velocities(times, angles, loop, period, rule)
    if loop:
        t2 = jnp.concatenate([times[1:], jnp.asarray(period, times.dtype)[None]])
        nxt = lambda x: jnp.roll(x, -1, axis=0)
        return times, t2, angles, nxt(angles), vel, nxt(vel)
    return times[:-1], times[1:], angles[:-1], angles[1:], vel[:-1], vel[1:]


def extremes(viaset: viapoints.ViaPointSet) -> CurveExtremes:
    """The exact extremes of a via-point set's curve (one set; vmap for a batch)."""
    times = jnp.asarray(viaset.times)
    angles = jnp.asarray(viaset.angles)
    dtype = jnp.result_type(times.dtype, angles.dtype)
    times, angles = times.astype(dtype), angles.astype(dtype)
    if times.shape[0] < 2 and not viaset.loop:  # one pose, held
        return CurveExtremes(jnp.zeros(angles.shape[1], dtype), angles[0], angles[0])
    period = None if viaset.period is None else jnp.asarray(viaset.period, dtype)
    t1, t2, a1, a2, v1, v2 = _segments(times, angles, period, viaset.loop, viaset.velocity_rule)
    h = (t2 - t1)[:, None]
    # velocity(s) = A s^2 + B s + C (viapoints._hermite's derivative, in rad/s)
    A = 6.0 * (a1 - a2) / h + 3.0 * v1 + 3.0 * v2
    B = -6.0 * (a1 - a2) / h - 4.0 * v1 - 2.0 * v2
    C = v1
    safe_a = jnp.where(A == 0, 1.0, A)
    vertex = jnp.clip(-B / (2.0 * safe_a), 0.0, 1.0)
    speed = lambda s: jnp.abs((A * s + B) * s + C)
    max_speed = jnp.maximum(jnp.maximum(speed(0.0), speed(1.0)), jnp.where(A == 0, 0.0, speed(vertex)))
    # angle extremes: the ends, and the roots of the velocity inside (0, 1), in the numerically
    # stable form (q = -(B + sign(B) sqrt(disc)) / 2, roots q / A and C / q): a nearly linear
    # velocity (A ~ 0, a segment of a nearly quadratic curve) keeps its root C / q accurate
    disc = B * B - 4.0 * A * C
    root = jnp.sqrt(jnp.maximum(disc, 0.0))
    q = -0.5 * (B + jnp.where(B >= 0, 1.0, -1.0) * root)
    safe_q = jnp.where(q == 0, 1.0, q)
    roots = [(q / safe_a, (A != 0)), (C / safe_q, (q != 0))]
    candidates = [jnp.zeros_like(A), jnp.ones_like(A)]
    valid = [jnp.ones_like(A, bool), jnp.ones_like(A, bool)]
    for r, defined in roots:
        candidates.append(r)
        valid.append(defined & (disc >= 0) & (r > 0) & (r < 1))

    def angle(s):
        s2, s3 = s * s, s * s * s
        return ((2 * s3 - 3 * s2 + 1) * a1 + (-2 * s3 + 3 * s2) * a2
                + h * ((s3 - 2 * s2 + s) * v1 + (s3 - s2) * v2))

    values = jnp.stack([angle(jnp.clip(s, 0.0, 1.0)) for s in candidates])  # [4, S, J]
    ok = jnp.stack(valid)
    lowest = jnp.min(jnp.where(ok, values, jnp.inf), axis=(0, 1))
    highest = jnp.max(jnp.where(ok, values, -jnp.inf), axis=(0, 1))
    return CurveExtremes(jnp.max(max_speed, axis=0), lowest, highest)


class Limits(NamedTuple):
    """What the projection keeps inside, per joint [J]: the speed (rad/s) and the range (rad),
    margins applied (:func:`limits_of`)."""

    max_speed: jax.Array
    lower: jax.Array
    upper: jax.Array


def limits_of(model, max_speed_rad_s: float = robot.SERVO_MAX_SPEED_RAD_S) -> Limits:
    """The robot's limits for all J joints (robot.JOINT_NAMES order), margins applied."""
    lo = [model.jnt_range[model.joint(n).id][0] for n in robot.JOINT_NAMES]
    hi = [model.jnt_range[model.joint(n).id][1] for n in robot.JOINT_NAMES]
    J = len(robot.JOINT_NAMES)
    return Limits(jnp.full(J, max_speed_rad_s * (1.0 - SPEED_MARGIN), jnp.float32),
                  jnp.asarray(lo, jnp.float32) + RANGE_MARGIN_RAD, jnp.asarray(hi, jnp.float32) - RANGE_MARGIN_RAD)


def feasible(viaset: viapoints.ViaPointSet, limits: Limits) -> jax.Array:
    """[J] bool: whether each joint's curve keeps inside the limits at every instant."""
    ext = extremes(viaset)
    return (ext.max_speed <= limits.max_speed) & (ext.min_angle >= limits.lower) & (ext.max_angle <= limits.upper)


def project_toward(anchor: viapoints.ViaPointSet, proposal: viapoints.ViaPointSet, limits: Limits,
                   steps: int = BISECTION_STEPS) -> viapoints.ViaPointSet:
    """The proposal pulled toward a feasible anchor, joint by joint, until it is feasible.

    anchor, proposal: sets with the same times, period and static fields (only the angles
    differ); the anchor must be feasible (:func:`feasible`), which learning keeps true by
    induction. Returns the set with angles a0 + lam_j (a - a0) for each joint j, lam_j the
    largest value in [0, 1] (to 2^-steps) whose curve is feasible: lam_j = 1 (the proposal
    itself) wherever the proposal is feasible. Pure; jit and vmap as needed.
    """
    a0 = jnp.asarray(anchor.angles)
    delta = jnp.asarray(proposal.angles) - a0

    def at(lam):
        return dataclasses.replace(anchor, angles=a0 + lam[None, :] * delta)

    ones = jnp.ones(a0.shape[1], a0.dtype)
    whole = feasible(at(ones), limits)

    def bisect(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        ok = feasible(at(mid), limits)
        return jnp.where(ok, mid, lo), jnp.where(ok, hi, mid)

    lo, _ = jax.lax.fori_loop(0, steps, bisect, (jnp.zeros_like(ones), ones))
    return at(jnp.where(whole, ones, lo))
