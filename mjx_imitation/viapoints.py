"""Via-point motions and their cubic trajectories (paper Sec. 3.4, Eqs. 5-7).

A motion is a set of via-points: at given times (seconds), joint angles of the robot. Between two
adjacent via-points each joint follows one cubic (Eq. 5, derivative Eq. 6) whose four coefficients
are fixed by the angles and angular velocities at both ends (Eq. 7). The angular velocities at the
via-points come from a *velocity rule* (see :func:`viapoint_velocities`).

The file format (JSON/YAML) is read and written by :mod:`mjx_imitation.viapoint_files`.

Arrays and batching
-------------------
:class:`ViaPointSet` is a JAX pytree: ``times[K]``, ``angles[K, J]`` (radians, the model's joint
order) and ``period`` are leaves; ``loop``, ``velocity_rule``, ``name`` and ``steps_per_cycle``
are static. K and J are static shapes. :func:`stack` makes a batch (leaves with a leading axis) that
``jax.vmap`` maps over, e.g. ``jax.vmap(evaluate, in_axes=(0, None))(batch, t)``. Loaded sets
hold float64 NumPy arrays (exact for saving); inside jit they take JAX's default float dtype.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np


__all__ = [
    "VELOCITY_RULES",
    "ViaPointSet",
    "from_arrays",
    "stack",
    "viapoint_velocities",
    "evaluate",
    "evaluate_arrays",
    "sample",
    "eq7_coefficients",
]

VELOCITY_RULES: tuple[str, ...] = ("neighbours", "zero")



# --------------------------------------------------------------------------------------------
# The via-point set
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class ViaPointSet:
    """One motion (or a batch of motions with leading batch axes on every leaf).

    Attributes:
      times: ``[K]`` via-point times in seconds, strictly increasing (leaf).
      angles: ``[K, J]`` joint angles in radians, columns in the model's joint order (leaf).
      period: for ``loop``, the time at which via-point 0 repeats (> ``times[-1]``), a float or
        scalar array (leaf); ``None`` when not looping.
      loop: whether the motion is a cycle (static).
      velocity_rule: ``"neighbours"`` or ``"zero"`` (static).
      name: the motion's name (static).
      steps_per_cycle: optional metadata, walking steps per cycle (static).
      motion: the motion this set performs when it is a style of another motion (static);
        None: the name (see :attr:`motion_label`).

    The static fields are part of the pytree structure: a function jitted with a set as argument
    compiles once per (loop, velocity_rule, name, steps_per_cycle, K, J). :func:`evaluate` and
    :func:`sample` pass only the arrays, ``loop`` and ``velocity_rule`` to their jitted cores.
    """

    times: Any
    angles: Any
    period: Any = None
    loop: bool = False
    velocity_rule: str = "neighbours"
    name: str = "motion"
    steps_per_cycle: int | None = None
    motion: str | None = None

    @property
    def motion_label(self) -> str:
        """The motion this set performs (segmentation's label): ``motion``, else ``name``."""
        return self.motion or self.name

    @property
    def num_viapoints(self) -> int:
        """K."""
        return int(np.shape(self.times)[-1])

    @property
    def num_joints(self) -> int:
        """J."""
        return int(np.shape(self.angles)[-1])

    def duration(self):
        """Seconds of one cycle (loop: ``period - times[0]``) or of the motion (``tK-1 - t0``)."""
        times = self.times
        if self.loop:
            return self.period - times[..., 0]
        return times[..., -1] - times[..., 0]


jax.tree_util.register_dataclass(
    ViaPointSet,
    data_fields=["times", "angles", "period"],
    meta_fields=["loop", "velocity_rule", "name", "steps_per_cycle", "motion"],
)


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _as_float_array(x):
    """NumPy float64 for Python/NumPy input (keeps values exact), JAX arrays unchanged."""
    if isinstance(x, jax.Array):
        return x
    return np.asarray(x, dtype=np.float64)


def from_arrays(
    times,
    angles,
    *,
    loop: bool = False,
    period=None,
    velocity_rule: str = "neighbours",
    name: str = "motion",
    steps_per_cycle: int | None = None,
) -> ViaPointSet:
    """A :class:`ViaPointSet` from arrays: ``times[..., K]`` seconds, ``angles[..., K, J]`` radians.

    Leading batch axes are allowed (then ``period`` has the batch shape). Concrete values are
    checked (shapes, finite, strictly increasing times, ``period > times[-1]``) and raise
    ``ValueError``; traced values (inside jit/vmap) are only shape-checked.
    """
    if velocity_rule not in VELOCITY_RULES:
        raise ValueError(f"velocity_rule must be one of {VELOCITY_RULES}, got {velocity_rule!r}")
    times = _as_float_array(times)
    angles = _as_float_array(angles)
    if times.ndim < 1 or angles.ndim != times.ndim + 1 or angles.shape[:-1] != times.shape:
        raise ValueError(
            "expected times[..., K] and angles[..., K, J], "
            f"got shapes {times.shape} and {angles.shape}"
        )
    if times.shape[-1] < 1:
        raise ValueError("a via-point set needs at least one via-point")
    loop = bool(loop)
    if loop:
        if period is None:
            raise ValueError("loop=True needs a period")
        if not isinstance(period, (int, float)):
            period = _as_float_array(period)
            if period.shape != times.shape[:-1]:
                raise ValueError(f"period has shape {period.shape}, expected {times.shape[:-1]}")
        else:
            period = float(period)
    elif period is not None:
        raise ValueError("period is only for loop=True")
    if all(_is_concrete(x) for x in (times, angles, period)):
        t = np.asarray(times, dtype=np.float64)
        a = np.asarray(angles, dtype=np.float64)
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(a))):
            raise ValueError("times and angles must be finite")
        if np.any(np.diff(t, axis=-1) <= 0):
            raise ValueError("via-point times must increase strictly")
        if loop:
            p = np.asarray(period, dtype=np.float64)
            if not np.all(np.isfinite(p)) or np.any(p <= t[..., -1]):
                raise ValueError("period must be finite and exceed the last via-point time")
    return ViaPointSet(
        times=times,
        angles=angles,
        period=period,
        loop=loop,
        velocity_rule=velocity_rule,
        name=str(name),
        steps_per_cycle=steps_per_cycle,
    )


def stack(viasets: Sequence[ViaPointSet]) -> ViaPointSet:
    """A batch (new leading axis on every leaf) of sets with the same K, J, loop and rule.

    The batch keeps the first set's ``name`` and ``steps_per_cycle``.
    """
    if not viasets:
        raise ValueError("stack needs at least one ViaPointSet")
    first = viasets[0]
    for i, v in enumerate(viasets):
        if (v.loop, v.velocity_rule) != (first.loop, first.velocity_rule):
            raise ValueError(f"viasets[{i}] differs from viasets[0] in loop or velocity_rule")
        if np.shape(v.angles) != np.shape(first.angles):
            raise ValueError(
                f"viasets[{i}] has angles of shape {np.shape(v.angles)}, "
                f"viasets[0] {np.shape(first.angles)}"
            )
    leaves = [v.times for v in viasets] + [v.angles for v in viasets]
    if first.loop:
        leaves += [v.period for v in viasets]
    xp = jnp if any(isinstance(x, jax.Array) for x in leaves) else np

    def st(xs):
        return xp.stack([xp.asarray(x, dtype=None if xp is jnp else np.float64) for x in xs])

    return dataclasses.replace(
        first,
        times=st([v.times for v in viasets]),
        angles=st([v.angles for v in viasets]),
        period=st([v.period for v in viasets]) if first.loop else None,
    )


# --------------------------------------------------------------------------------------------
# Trajectory: velocities at via-points, cubic segments (Eqs. 5-7)
# --------------------------------------------------------------------------------------------


def _check_static(loop, period, rule):
    if rule not in VELOCITY_RULES:
        raise ValueError(f"velocity rule must be one of {VELOCITY_RULES}, got {rule!r}")
    if loop and period is None:
        raise ValueError("loop=True needs a period")


def _checked_arrays(times, angles, loop, period, rule):
    """The static arguments checked, and times [K] / angles [K, J] in their common float dtype."""
    _check_static(loop, period, rule)
    times = jnp.asarray(times)
    angles = jnp.asarray(angles)
    dtype = jnp.result_type(times.dtype, angles.dtype)
    return times.astype(dtype), angles.astype(dtype), dtype


def _velocities(times, angles, loop, period, rule):
    """Un-jitted body of :func:`viapoint_velocities`."""
    times, angles, dtype = _checked_arrays(times, angles, loop, period, rule)
    num = times.shape[0]
    if rule == "zero":
        return jnp.zeros_like(angles)
    if loop:
        # Wrap-around neighbours: via-point 0 recurs at `period`, so the gap after the last
        # via-point (and before the first) is period - times[-1].
        wrap = (jnp.asarray(period, dtype) - times[-1])[None]
        dt = jnp.diff(times)
        h_prev = jnp.concatenate([wrap, dt])
        h_next = jnp.concatenate([dt, wrap])
        a_prev = jnp.roll(angles, 1, axis=0)
        a_next = jnp.roll(angles, -1, axis=0)
        return _three_point(angles, a_prev, a_next, h_prev, h_next)
    if num < 3:
        return jnp.zeros_like(angles)
    h_prev = times[1:-1] - times[:-2]
    h_next = times[2:] - times[1:-1]
    inner = _three_point(angles[1:-1], angles[:-2], angles[2:], h_prev, h_next)
    zero = jnp.zeros_like(angles[:1])
    return jnp.concatenate([zero, inner, zero], axis=0)


def _three_point(a, a_prev, a_next, h_prev, h_next):
    """Derivative at the middle point of the parabola through three unevenly spaced points.

    ``v = (h_next * d_prev + h_prev * d_next) / (h_prev + h_next)`` with the slopes
    ``d_prev = (a - a_prev) / h_prev`` and ``d_next = (a_next - a) / h_next``; the same as
    ``numpy.gradient``'s second-order interior rule, exact for quadratics.
    """
    hp = h_prev[:, None]
    hn = h_next[:, None]
    d_prev = (a - a_prev) / hp
    d_next = (a_next - a) / hn
    return (hn * d_prev + hp * d_next) / (hp + hn)


@partial(jax.jit, static_argnames=("loop", "rule"))
def viapoint_velocities(times, angles, loop: bool, period, rule: str):
    """Angular velocities ``[K, J]`` (rad/s) at the via-points.

    Rules:
      ``"zero"``: all zero (every via-point is a momentary rest).
      ``"neighbours"``: the three-point rule on uneven spacing, i.e. the slope at via-point k of
        the parabola through via-points k-1, k, k+1:
        ``v_k = (h_k d_{k-1} + h_{k-1} d_k) / (h_{k-1} + h_k)`` with ``h_k = t_{k+1} - t_k`` and
        ``d_k = (theta_{k+1} - theta_k) / h_k``. Without ``loop`` the first and last via-points
        get zero velocity (the motion starts and ends at rest); with ``loop`` the neighbours wrap
        around (via-point K-1 precedes 0, via-point 0 follows K-1 at time ``period``), so the
        cycle joins with continuous angle and velocity.

    Args:
      times: ``[K]`` seconds, strictly increasing (traced).
      angles: ``[K, J]`` radians (traced).
      loop: static.
      period: time at which via-point 0 repeats (traced scalar), or ``None`` without ``loop``.
      rule: static, one of :data:`VELOCITY_RULES`.
    """
    return _velocities(times, angles, loop, period, rule)


def _hermite(t1, t2, a1, a2, v1, v2, t):
    """The cubic of one segment in local time ``s = (t - t1) / h``, angle and velocity.

    Algebraically the cubic of Eq. 7 (same end angles and end velocities), written in the Hermite
    basis, which is well conditioned for any absolute time.
    """
    h = t2 - t1
    s = jnp.clip((t - t1) / h, 0.0, 1.0)
    s2 = s * s
    s3 = s2 * s
    h00 = 2.0 * s3 - 3.0 * s2 + 1.0
    h10 = s3 - 2.0 * s2 + s
    h01 = -2.0 * s3 + 3.0 * s2
    h11 = s3 - s2
    angle = h00 * a1 + h01 * a2 + h * (h10 * v1 + h11 * v2)
    velocity = (
        (6.0 * (s2 - s) / h) * (a1 - a2)
        + (3.0 * s2 - 4.0 * s + 1.0) * v1
        + (3.0 * s2 - 2.0 * s) * v2
    )
    return angle, velocity


def _segment_ends(times, angles, vel, loop, period, i):
    """End data (t1, t2, a1, a2, v1, v2) of segment ``i`` (traced index).

    Segments: ``i`` joins via-point ``i`` to ``i + 1``; with ``loop`` segment K-1 joins the last
    via-point to via-point 0 repeated at ``period``.
    """
    num = times.shape[0]
    if loop:
        j = (i + 1) % num
        t2 = jnp.where(i + 1 == num, jnp.asarray(period, times.dtype), times[j])
    else:
        j = i + 1
        t2 = times[j]
    return times[i], t2, angles[i], angles[j], vel[i], vel[j]


def _evaluate(times, angles, t, loop, period, rule):
    """Un-jitted body of :func:`evaluate_arrays`."""
    times, angles, dtype = _checked_arrays(times, angles, loop, period, rule)
    t = jnp.asarray(t, dtype)
    num = times.shape[0]
    vel = _velocities(times, angles, loop, period, rule)
    t0 = times[0]
    if loop:
        period = jnp.asarray(period, dtype)
        tm = t0 + jnp.mod(t - t0, period - t0)
        # Segment index: how many of times[1:] are <= tm, in [0, K-1].
        i = jnp.sum(tm >= times[1:]).astype(jnp.int32)
        ends = _segment_ends(times, angles, vel, loop, period, i)
        return _hermite(*ends, tm)
    if num == 1:
        return angles[0], jnp.zeros_like(angles[0])
    tm = jnp.clip(t, t0, times[-1])
    i = jnp.sum(tm >= times[1:-1]).astype(jnp.int32)  # in [0, K-2]
    ends = _segment_ends(times, angles, vel, loop, period, i)
    angle, velocity = _hermite(*ends, tm)
    # Before the first and after the last via-point the pose is held.
    velocity = jnp.where((t < t0) | (t > times[-1]), 0.0, velocity)
    return angle, velocity


@partial(jax.jit, static_argnames=("loop", "rule"))
def evaluate_arrays(times, angles, t, loop: bool = False, period=None, rule: str = "neighbours"):
    """Angle ``[J]`` (rad) and angular velocity ``[J]`` (rad/s) at scalar time ``t``.

    ``times[K]``, ``angles[K, J]``, ``period`` and ``t`` may be traced; ``loop`` and ``rule`` are
    static. With ``loop``, ``t`` is taken modulo the cycle (``t0 + (t - t0) mod (period - t0)``,
    any number of cycles, negative times too); without, ``t`` is clamped to ``[t0, tK-1]`` (the
    first and last poses are held, with zero velocity).
    """
    return _evaluate(times, angles, t, loop, period, rule)


def evaluate(viaset: ViaPointSet, t):
    """Angle ``[J]`` and velocity ``[J]`` of ``viaset`` at scalar time ``t`` (jitted, vmappable).

    See :func:`evaluate_arrays`; batch with ``jax.vmap(evaluate, in_axes=(0, None))``.
    """
    return evaluate_arrays(
        viaset.times,
        viaset.angles,
        t,
        loop=viaset.loop,
        period=viaset.period,
        rule=viaset.velocity_rule,
    )


@partial(jax.jit, static_argnames=("loop", "rule", "with_velocity"))
def _sample(times, angles, period, ts, loop, rule, with_velocity):
    angle, velocity = jax.vmap(lambda t: _evaluate(times, angles, t, loop, period, rule))(ts)
    return (angle, velocity) if with_velocity else angle


def sample(viaset: ViaPointSet, times, with_velocity: bool = False):
    """Angles ``[T, J]`` at ``times[T]`` (``evaluate`` vmapped over time); with ``with_velocity``
    also the velocities ``[T, J]``. Usable inside ``lax.scan`` and under ``jax.vmap`` over sets."""
    return _sample(
        viaset.times,
        viaset.angles,
        viaset.period,
        times,
        loop=viaset.loop,
        rule=viaset.velocity_rule,
        with_velocity=with_velocity,
    )


def eq7_coefficients(t1, t2, theta1, dtheta1, theta2, dtheta2):
    """Coefficients ``(a, b, c, d)`` of Eq. 7 in absolute time, literally as in the paper.

    ``theta(t) = a t^3 + b t^2 + c t + d`` (Eq. 5), ``theta'(t) = 3a t^2 + 2b t + c`` (Eq. 6), with
    the angles and angular velocities at ``t1`` and ``t2`` given. Solved as the 4x4 linear system;
    ill-conditioned for large ``t`` (the trajectory functions use the local Hermite form instead).
    Angles and velocities may have a trailing joint axis ``[J]``.
    """
    t1 = jnp.asarray(t1)
    t2 = jnp.asarray(t2)
    one = jnp.ones_like(t1)
    zero = jnp.zeros_like(t1)
    m = jnp.stack(
        [
            jnp.stack([t1**3, t1**2, t1, one]),
            jnp.stack([3 * t1**2, 2 * t1, one, zero]),
            jnp.stack([t2**3, t2**2, t2, one]),
            jnp.stack([3 * t2**2, 2 * t2, one, zero]),
        ]
    )
    rhs = jnp.stack(jnp.broadcast_arrays(theta1, dtheta1, theta2, dtheta2))
    flat = rhs.reshape(4, -1)
    coef = jnp.linalg.solve(m, flat).reshape(rhs.shape)
    return coef[0], coef[1], coef[2], coef[3]
