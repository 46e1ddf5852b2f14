"""What the similarity, period and phase functions share: the masks, dtypes and checks, the masked
Eq. 2 mean, interpolation of robot postures, and the jit that fills in defaults."""

from __future__ import annotations

import functools
import inspect

import jax
import jax.numpy as jnp



_EPS = 1e-9
# Below this mean squared deviation from the mean posture (per link, dimensionless) a window is
# treated as motionless: its centred autocorrelation is all zeros and it has no period.
_MIN_VARIANCE = 1e-8
_HIGHEST = jax.lax.Precision.HIGHEST


def _check_phi(name: str, phi) -> None:
    if phi.ndim != 3 or phi.shape[-1] != 3:
        raise ValueError(f"{name} must have shape [T, N, 3], got {tuple(phi.shape)}")


def _float_dtype(*arrays):
    dtype = jnp.result_type(*arrays)
    if not jnp.issubdtype(dtype, jnp.floating):
        dtype = jnp.result_type(float)
    return dtype


def _as_mask(mask, num_frames: int, dtype):
    """[T] float mask (1 valid, 0 padding); all ones when ``mask`` is None."""
    if mask is None:
        return jnp.ones((num_frames,), dtype)
    mask = jnp.asarray(mask)
    if mask.shape != (num_frames,):
        raise ValueError(f"mask must have shape ({num_frames},), got {tuple(mask.shape)}")
    return mask.astype(dtype)


def _human_robot(human_phi, robot_phi, robot_name: str):
    """A human window and a robot motion checked and cast for Eq. 2 against each other.

    Args:
      human_phi: [T, N, 3] human window.
      robot_phi: [R, N, 3] robot postures (any R: the caller samples them onto the T frames).
      robot_name: the robot argument's name, for the error messages.
    Returns:
      (human_phi, robot_phi, dtype): both as arrays of their common float dtype. Raises
      ValueError for a wrong shape or different numbers of links N. The mask is left to the
      caller (:func:`_as_mask`, after its own argument checks).
    """
    human_phi = jnp.asarray(human_phi)
    robot_phi = jnp.asarray(robot_phi)
    _check_phi("human_phi", human_phi)
    _check_phi(robot_name, robot_phi)
    if human_phi.shape[1] != robot_phi.shape[1]:
        raise ValueError(f"human_phi and {robot_name} must have the same number of links")
    dtype = _float_dtype(human_phi, robot_phi)
    return human_phi.astype(dtype), robot_phi.astype(dtype), dtype


def _safe_normalize(v):
    norm = jnp.linalg.norm(v, axis=-1, keepdims=True)
    return v / jnp.maximum(norm, _EPS)


def masked_similarity(human_phi, robot_phi, m):
    """Eq. 2 with frame weights m[T]; NaN when no frame is valid."""
    # elementwise product and sum, not einsum: a dot_general could run in TF32 on GPUs.
    per_frame = jnp.sum(human_phi * robot_phi, axis=(1, 2)) / human_phi.shape[1]
    count = jnp.sum(m)
    total = jnp.sum(per_frame * m)
    return jnp.where(count > 0, total / jnp.maximum(count, 1), jnp.nan)


def _sample_wrapped(cycle_phi, u, length):
    """Cycle postures at fractional frames u[...] (wrap-around modulo ``length``), nlerp."""
    u0 = jnp.floor(u)
    w = (u - u0)[..., None, None]
    i0 = jnp.mod(u0.astype(jnp.int32), length)
    i1 = jnp.mod(i0 + 1, length)
    v = (1.0 - w) * cycle_phi[i0] + w * cycle_phi[i1]
    return _safe_normalize(v)


def sample_clamped(phi, u, length):
    """Postures at fractional frames u[...] clamped to [0, length - 1] (hold the ends), nlerp."""
    u = jnp.clip(u, 0.0, jnp.asarray(length - 1, u.dtype))
    u0 = jnp.floor(u)
    w = (u - u0)[..., None, None]
    i0 = u0.astype(jnp.int32)
    i1 = jnp.minimum(i0 + 1, length - 1)
    v = (1.0 - w) * phi[i0] + w * phi[i1]
    return _safe_normalize(v)


def _jit(static_argnames=()):
    """jax.jit that fills in defaults and passes every argument by name.

    So ``f(x)`` and ``f(x, harmonic_ratio=0.8)`` (the default) share one compiled function: a
    plain jax.jit treats an omitted and a given keyword as different call signatures. The
    jitted function itself is available as ``f.jitted``.
    """

    def wrap(fun):
        jitted = jax.jit(fun, static_argnames=static_argnames)
        sig = inspect.signature(fun)

        @functools.wraps(fun)
        def call(*args, **kwargs):
            bound = sig.bind(*args, **kwargs)
            bound.apply_defaults()
            return jitted(**bound.arguments)

        call.jitted = jitted
        return call

    return wrap
