"""Via-point motions and their cubic trajectories (paper Sec. 3.4, Eqs. 5-7).

A motion is a set of via-points: at given times (seconds), joint angles of the robot. Between two
adjacent via-points each joint follows one cubic (Eq. 5, derivative Eq. 6) whose four coefficients
are fixed by the angles and angular velocities at both ends (Eq. 7). The angular velocities at the
via-points come from a *velocity rule* (see :func:`viapoint_velocities`).

File format
-----------
JSON (``.json``) or YAML (``.yaml``/``.yml``), chosen by the file's suffix; the same keys in both::

    # angles in degrees, times in seconds (or milliseconds with time_unit: ms)
    name: walk                  # optional, default: the file's stem
    motion: walk                # optional, default: the name. The motion this set performs, the
                                #   label segmentation gives (several styles of one motion, e.g.
                                #   wave_right and wave_right_sweep, share it)
    time_unit: s                # optional, default s; or ms: every time and the period are in
                                #   milliseconds (the loader divides them by 1000)
    loop: true                  # optional, default false. A loopable cycle: after the last
                                #   via-point the motion returns smoothly to via-point 0
    period: 1.2                 # required if loop is true, forbidden otherwise: the time at which
                                #   via-point 0 repeats; must exceed the last via-point's time.
                                #   The cycle lasts period - viapoints[0].time seconds.
    velocity_rule: neighbours   # optional, default neighbours; or zero (see viapoint_velocities)
    steps_per_cycle: 2          # optional metadata: walking steps per cycle (positive integer)
    joints: [left_hip_pitch, left_knee_pitch]   # the columns of `angles`, model joint names
    viapoints:                  # at least one; times strictly increasing
      - {time: 0.0, angles: [0.0, 10.0]}        # one angle (degrees) per entry of `joints`
      - {time: 0.6, angles: [-5.0, 35.5]}
    metadata: {}                # optional: any mapping, not interpreted (e.g. the provenance and
                                #   servo units of an export, mjx_imitation.export); save omits it

Joints of the model that ``joints`` does not list take the value of the ``default_deg`` pose given
to :func:`load` (zeros by default). No other keys are allowed, at the top level or in a via-point,
so a misspelt key is an error rather than silently ignored. Numbers may be integers or floats (YAML
``1e-3`` is read as a float); booleans are not numbers; NaN and infinities are rejected.

Every problem raises :class:`~mjx_imitation.errors.InputFileError` with a message naming the file
and the entry, for example::

    walk.yaml: viapoints[3].angles[2] (left_knee_pitch): 130.0 deg outside joint range [-5.0, 120.0]

:func:`save` writes the same format (one via-point per line, degrees rounded to 1e-10 deg, times
and period exactly), so ``load(save(v))`` reproduces ``v`` to better than 1e-9 deg.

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
import difflib
import json
import math
import re
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from mjx_imitation.errors import InputFileError

__all__ = [
    "VELOCITY_RULES",
    "ViaPointSet",
    "from_arrays",
    "stack",
    "load",
    "save",
    "viapoint_velocities",
    "evaluate",
    "evaluate_arrays",
    "sample",
    "eq7_coefficients",
]

VELOCITY_RULES: tuple[str, ...] = ("neighbours", "zero")

_TOP_KEYS = ("name", "loop", "period", "velocity_rule", "steps_per_cycle", "joints", "viapoints")
_OPTIONAL_TOP_KEYS = ("time_unit", "metadata", "motion")  # allowed too; not listed in unknown-key messages
TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1000.0}  # time_unit -> file units per second
_VIAPOINT_KEYS = ("time", "angles")
_SUFFIXES = {".json": "json", ".yaml": "yaml", ".yml": "yaml"}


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


def _velocities(times, angles, loop, period, rule):
    """Un-jitted body of :func:`viapoint_velocities`."""
    _check_static(loop, period, rule)
    times = jnp.asarray(times)
    angles = jnp.asarray(angles)
    dtype = jnp.result_type(times.dtype, angles.dtype)
    times = times.astype(dtype)
    angles = angles.astype(dtype)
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
    _check_static(loop, period, rule)
    times = jnp.asarray(times)
    angles = jnp.asarray(angles)
    dtype = jnp.result_type(times.dtype, angles.dtype)
    times = times.astype(dtype)
    angles = angles.astype(dtype)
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


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


class _YamlLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys and reads ``1e-3`` as a float (as YAML 1.2 does)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            self.flatten_mapping(node)
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                try:
                    duplicate = key in seen
                except TypeError:
                    continue  # unhashable key: the base class reports it
                if duplicate:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r}", key_node.start_mark
                    )
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


_YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


class _DuplicateJsonKey(Exception):
    pass


def _json_pairs(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateJsonKey(key)
        out[key] = value
    return out


def _format_of(path: Path) -> str:
    fmt = _SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise InputFileError(
            path, f"unsupported file suffix {path.suffix!r} (expected .json, .yaml or .yml)"
        )
    return fmt


def _read(path: Path):
    fmt = _format_of(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileError(path, "file not found") from None
    except UnicodeDecodeError:
        raise InputFileError(path, "not UTF-8 text") from None
    except OSError as e:
        raise InputFileError(path, f"cannot read: {e.strerror or e}") from None
    if fmt == "json":
        try:
            return json.loads(text, object_pairs_hook=_json_pairs)
        except json.JSONDecodeError as e:
            raise InputFileError(
                path, f"invalid JSON: {e.msg} (column {e.colno})", e.lineno
            ) from None
        except _DuplicateJsonKey as e:
            raise InputFileError(path, f"invalid JSON: duplicate key {e.args[0]!r}") from None
    try:
        return yaml.load(text, Loader=_YamlLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        problem = e.problem or e.context or "syntax error"
        raise InputFileError(
            path, f"invalid YAML: {problem}", mark.line + 1 if mark else None
        ) from None
    except yaml.YAMLError as e:
        raise InputFileError(path, f"invalid YAML: {e}") from None


def _type_name(x) -> str:
    if x is None:
        return "null"
    if isinstance(x, bool):
        return "a boolean"
    if isinstance(x, (int, float)):
        return "a number"
    if isinstance(x, str):
        return "a string"
    if isinstance(x, Mapping):
        return "a mapping"
    if isinstance(x, (list, tuple)):
        return "a list"
    return type(x).__name__


def _num(x) -> str:
    return repr(float(x))


def _number(path, where: str, x, what: str = "a number") -> float:
    """A finite float, or InputFileError."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        shown = repr(x) if isinstance(x, str) else _type_name(x)
        raise InputFileError(path, f"expected {what}, got {shown}", where)
    v = float(x)
    if not math.isfinite(v):
        raise InputFileError(path, f"not finite ({v!r})", where)
    return v


def _check_keys(path, where, data: Mapping, allowed: Sequence[str], also: Sequence[str] = ()):
    for key in data:
        if key not in allowed and key not in also:
            near = difflib.get_close_matches(str(key), tuple(allowed) + tuple(also), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise InputFileError(
                path, f"unknown key {key!r} (expected {', '.join(allowed)}){hint}", where
            )


def _range_table(joint_names, joint_ranges_deg):
    table = {}
    if joint_ranges_deg is None:
        return table
    for name, rng in joint_ranges_deg.items():
        lo, hi = (float(v) for v in rng)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise ValueError(f"joint range of {name!r} must be (lo, hi) with lo <= hi, got {rng!r}")
        table[name] = (lo, hi)
    return table


def _default_pose(joint_names, default_deg) -> np.ndarray:
    num = len(joint_names)
    if default_deg is None:
        return np.zeros(num)
    if isinstance(default_deg, Mapping):
        unknown = [k for k in default_deg if k not in joint_names]
        if unknown:
            raise ValueError(f"default_deg names unknown joints {unknown}")
        return np.array([float(default_deg.get(n, 0.0)) for n in joint_names])
    pose = np.asarray(default_deg, dtype=np.float64)
    if pose.shape != (num,):
        raise ValueError(
            f"default_deg must have {num} values (one per joint), got shape {pose.shape}"
        )
    return pose


def load(
    path,
    joint_names: Sequence[str],
    joint_ranges_deg: Mapping[str, tuple[float, float]] | None = None,
    default_deg: Mapping[str, float] | Sequence[float] | None = None,
) -> ViaPointSet:
    """Read and validate a via-point file (format: module docstring).

    Args:
      path: a ``.json``, ``.yaml`` or ``.yml`` file.
      joint_names: the model's J joints, in the order of the returned ``angles`` columns.
      joint_ranges_deg: ``name -> (lo, hi)`` in degrees, inclusive; joints without an entry (or
        all, if ``None``) are not range-checked.
      default_deg: pose (degrees) for the joints the file does not list: a mapping
        ``name -> deg`` (missing names 0) or J values in ``joint_names`` order; ``None``: zeros.

    Returns:
      A :class:`ViaPointSet` with float64 NumPy ``times[K]`` and ``angles[K, J]`` in radians.

    Raises:
      InputFileError: the file is missing, unparsable or invalid (the message names the entry).
      ValueError: the arguments themselves are inconsistent.
    """
    path = Path(path)
    joint_names = [str(n) for n in joint_names]
    if len(set(joint_names)) != len(joint_names):
        raise ValueError("joint_names has duplicates")
    ranges = _range_table(joint_names, joint_ranges_deg)
    pose = _default_pose(joint_names, default_deg)
    data = _read(path)
    return _parse(path, data, joint_names, ranges, pose)


def _parse(path: Path, data, joint_names, ranges, pose) -> ViaPointSet:
    if data is None:
        raise InputFileError(path, "empty file (expected a mapping with joints and viapoints)")
    if not isinstance(data, Mapping):
        raise InputFileError(path, f"expected a mapping at the top level, got {_type_name(data)}")
    _check_keys(path, None, data, _TOP_KEYS, _OPTIONAL_TOP_KEYS)
    for key in ("joints", "viapoints"):
        if key not in data:
            raise InputFileError(path, f"missing field {key!r}")

    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise InputFileError(path, f"expected a non-empty string, got {_type_name(name)}", "name")
    motion = data.get("motion")
    if motion is not None and (not isinstance(motion, str) or not motion):
        raise InputFileError(
            path, f"expected a non-empty string, got {_type_name(motion)}", "motion"
        )

    unit = data.get("time_unit", "s")
    if not (isinstance(unit, str) and unit in TIME_UNITS):
        shown = repr(unit) if isinstance(unit, str) else _type_name(unit)
        raise InputFileError(path, f"unknown unit {shown} (expected 's' or 'ms')", "time_unit")
    per_second = TIME_UNITS[unit]

    metadata = data.get("metadata", {})
    if not isinstance(metadata, Mapping):
        raise InputFileError(path, f"expected a mapping, got {_type_name(metadata)}", "metadata")

    loop = data.get("loop", False)
    if not isinstance(loop, bool):
        raise InputFileError(path, f"expected true or false, got {_type_name(loop)}", "loop")

    period = None
    if loop:
        if "period" not in data:
            raise InputFileError(path, "missing field 'period' (required when loop is true)")
        period = _number(path, "period", data["period"])
    elif "period" in data:
        raise InputFileError(path, "only allowed when loop is true", "period")

    rule = data.get("velocity_rule", "neighbours")
    if rule not in VELOCITY_RULES:
        shown = repr(rule) if isinstance(rule, str) else _type_name(rule)
        raise InputFileError(
            path, f"unknown rule {shown} (expected 'neighbours' or 'zero')", "velocity_rule"
        )

    steps = data.get("steps_per_cycle")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        shown = repr(steps) if isinstance(steps, (int, float, str)) else _type_name(steps)
        raise InputFileError(path, f"expected a positive integer, got {shown}", "steps_per_cycle")

    joints = data["joints"]
    if not isinstance(joints, list):
        raise InputFileError(
            path, f"expected a list of joint names, got {_type_name(joints)}", "joints"
        )
    index = {n: i for i, n in enumerate(joint_names)}
    columns: list[int] = []
    first_seen: dict[str, int] = {}
    for c, jn in enumerate(joints):
        where = f"joints[{c}]"
        if not isinstance(jn, str):
            raise InputFileError(path, f"expected a joint name, got {_type_name(jn)}", where)
        if jn not in index:
            near = difflib.get_close_matches(jn, joint_names, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise InputFileError(path, f"unknown joint {jn!r}{hint}", where)
        if jn in first_seen:
            raise InputFileError(
                path, f"duplicate joint {jn!r} (also joints[{first_seen[jn]}])", where
            )
        first_seen[jn] = c
        columns.append(index[jn])

    # Joints the file leaves to the default pose must have it inside their range.
    listed = set(first_seen)
    for n, v in zip(joint_names, pose, strict=True):
        if n not in listed and n in ranges:
            lo, hi = ranges[n]
            if not lo <= v <= hi:
                raise InputFileError(
                    path,
                    f"joint {n!r} is not listed and its default {_num(v)} deg is outside joint "
                    f"range [{_num(lo)}, {_num(hi)}]",
                    "joints",
                )

    vps = data["viapoints"]
    if not isinstance(vps, list):
        raise InputFileError(
            path, f"expected a list of via-points, got {_type_name(vps)}", "viapoints"
        )
    if not vps:
        raise InputFileError(path, "empty list (at least one via-point is needed)", "viapoints")

    num_cols = len(columns)
    times = np.empty(len(vps))
    angles_deg = np.tile(pose, (len(vps), 1))
    for k, vp in enumerate(vps):
        where = f"viapoints[{k}]"
        if not isinstance(vp, Mapping):
            raise InputFileError(
                path, f"expected a mapping with 'time' and 'angles', got {_type_name(vp)}", where
            )
        _check_keys(path, where, vp, _VIAPOINT_KEYS)
        for key in _VIAPOINT_KEYS:
            if key not in vp:
                raise InputFileError(path, f"missing field {key!r}", where)
        t = _number(path, f"{where}.time", vp["time"])
        if k > 0 and not t > times[k - 1]:
            raise InputFileError(
                path,
                f"{_num(t)} is not after viapoints[{k - 1}].time {_num(times[k - 1])} "
                "(times must increase strictly)",
                f"{where}.time",
            )
        times[k] = t
        row = vp["angles"]
        if not isinstance(row, list):
            raise InputFileError(
                path, f"expected a list of angles, got {_type_name(row)}", f"{where}.angles"
            )
        if len(row) != num_cols:
            raise InputFileError(
                path,
                f"expected {num_cols} values (one per entry of joints), got {len(row)}",
                f"{where}.angles",
            )
        for c, x in enumerate(row):
            jn = joints[c]
            awhere = f"{where}.angles[{c}] ({jn})"
            v = _number(path, awhere, x, "an angle in degrees")
            if jn in ranges:
                lo, hi = ranges[jn]
                if not lo <= v <= hi:
                    raise InputFileError(
                        path, f"{_num(v)} deg outside joint range [{_num(lo)}, {_num(hi)}]", awhere
                    )
            angles_deg[k, columns[c]] = v

    if loop and not period > times[-1]:
        raise InputFileError(
            path,
            f"{_num(period)} must exceed the last via-point time "
            f"{_num(times[-1])} (viapoints[{len(vps) - 1}].time)",
            "period",
        )

    if per_second != 1.0:  # division (not * 1e-3): exact for times written as seconds * 1000
        times = times / per_second
        period = None if period is None else period / per_second
    return ViaPointSet(
        times=times,
        angles=np.deg2rad(angles_deg),
        period=period,
        loop=loop,
        velocity_rule=rule,
        name=name,
        steps_per_cycle=steps,
        motion=None if motion in (None, name) else motion,
    )


_YAML_PLAIN = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")


def _yaml_str(s: str) -> str:
    if _YAML_PLAIN.fullmatch(s) and yaml.load(s, Loader=_YamlLoader) == s:  # noqa: S506
        return s
    return json.dumps(s, ensure_ascii=False)


def _float_text(x: float, fmt: str) -> str:
    r = repr(float(x) + 0.0)  # + 0.0: no "-0.0"
    if fmt == "yaml" and "e" in r:
        mant, exp = r.split("e")
        if "." not in mant:
            mant += ".0"  # YAML 1.1 readers need a dot: 1e-05 -> 1.0e-05
        r = f"{mant}e{exp}"
    return r


def save(path, viaset: ViaPointSet, joint_names: Sequence[str]) -> None:
    """Write ``viaset`` (one set, not a batch) to ``path`` in the format :func:`load` reads.

    All J joints are written, in ``joint_names`` order; angles in degrees rounded to 1e-10 deg,
    times and period exactly (shortest round-trip decimal).
    """
    path = Path(path)
    fmt = _format_of(path)
    times = np.asarray(viaset.times, dtype=np.float64)
    angles = np.asarray(viaset.angles, dtype=np.float64)
    joint_names = [str(n) for n in joint_names]
    if times.ndim != 1 or angles.shape != (times.shape[0], len(joint_names)):
        raise ValueError(
            f"save needs one set with angles [K, {len(joint_names)}] matching joint_names; "
            f"got times {times.shape}, angles {angles.shape}"
        )
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(angles))):
        raise ValueError("cannot save non-finite times or angles")
    deg = [[round(float(v), 10) for v in row] for row in np.rad2deg(angles)]

    header: list[tuple[str, Any]] = [("name", viaset.name)]
    if viaset.motion is not None and viaset.motion != viaset.name:
        header.append(("motion", viaset.motion))
    header.append(("loop", viaset.loop))
    if viaset.loop:
        header.append(("period", float(np.asarray(viaset.period, dtype=np.float64))))
    header.append(("velocity_rule", viaset.velocity_rule))
    if viaset.steps_per_cycle is not None:
        header.append(("steps_per_cycle", int(viaset.steps_per_cycle)))

    def value(v, f):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            return _float_text(v, f)
        return _yaml_str(v) if f == "yaml" else json.dumps(v, ensure_ascii=False)

    def row_text(t, row, f):
        nums = ", ".join(_float_text(v, f) for v in row)
        if f == "yaml":
            return f"{{time: {_float_text(t, f)}, angles: [{nums}]}}"
        return f'{{"time": {_float_text(t, f)}, "angles": [{nums}]}}'

    if fmt == "yaml":
        lines = [
            "# mjx_imitation via-points: times in seconds, angles in degrees (columns: joints)"
        ]
        lines += [f"{k}: {value(v, fmt)}" for k, v in header]
        lines.append(f"joints: [{', '.join(_yaml_str(n) for n in joint_names)}]")
        lines.append("viapoints:")
        lines += [f"  - {row_text(t, row, fmt)}" for t, row in zip(times, deg, strict=True)]
        text = "\n".join(lines) + "\n"
    else:
        lines = ["{"]
        lines += [f"  {json.dumps(k)}: {value(v, fmt)}," for k, v in header]
        lines.append(f'  "joints": {json.dumps(joint_names, ensure_ascii=False)},')
        lines.append('  "viapoints": [')
        rows = [f"    {row_text(t, row, fmt)}" for t, row in zip(times, deg, strict=True)]
        lines.append(",\n".join(rows))
        lines.append("  ]")
        lines.append("}")
        text = "\n".join(lines) + "\n"
    path.write_text(text, encoding="utf-8")
