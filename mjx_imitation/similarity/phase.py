"""Eq. 4: S(alpha) of a human cycle against the robot's, warped to the robot's period, and the
phase alpha_m at its maximum."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_imitation.similarity.common import (_as_mask, _check_phi, _float_dtype, _human_robot, _jit, masked_similarity,
                                             _sample_wrapped)


class Phase(NamedTuple):
    """Result of :func:`phase` (Eq. 4).

    Attributes:
      alpha_s: [] phase alpha_m in seconds of robot time, in [0, P): the robot time that matches
        the first human frame of the window. Sub-grid (parabolic refinement on the circular grid).
      alpha_frac: [] the same as a fraction of the robot cycle, in [0, 1).
      s_alpha: [num_alpha] S(alpha) on the grid alpha_k = k P / num_alpha.
      alpha_grid_s: [num_alpha] that grid, in seconds.
      s_max: [] max_k S(alpha_k), the similarity at the phase (the S_m of Sec. 4.2 on the grid).
    """

    alpha_s: jax.Array
    alpha_frac: jax.Array
    s_alpha: jax.Array
    alpha_grid_s: jax.Array
    s_max: jax.Array


@_jit()
def sample_cycle(robot_cycle_phi, times_s, robot_period_s, cycle_frames=None):
    """Postures of a closed robot cycle at arbitrary robot times, with wrap-around.

    ``robot_cycle_phi[k]`` is the posture at robot time k P / Pf (k = 0..Pf-1, Pf = cycle_frames),
    and the cycle closes (time P is frame 0 again). Linear interpolation, renormalised.

    Args:
      robot_cycle_phi: [Pf_max, N, 3] one robot cycle (frames beyond ``cycle_frames`` ignored).
      times_s: [...] robot times in seconds (any real value; taken modulo P).
      robot_period_s: [] P, the robot cycle period (s).
      cycle_frames: optional int [] number of valid cycle frames Pf (default Pf_max), may be
        traced so that cycles padded to one length can be vmapped.
    Returns:
      [..., N, 3] unit postures.
    """
    robot_cycle_phi = jnp.asarray(robot_cycle_phi)
    _check_phi("robot_cycle_phi", robot_cycle_phi)
    dtype = _float_dtype(robot_cycle_phi, times_s)
    length = robot_cycle_phi.shape[0] if cycle_frames is None else jnp.asarray(cycle_frames)
    big_p = jnp.asarray(robot_period_s, dtype)
    u = jnp.asarray(times_s, dtype) / big_p * jnp.asarray(length, dtype)
    return _sample_wrapped(robot_cycle_phi.astype(dtype), u, length)


@_jit(("num_frames",))
def warp_cycle(
    robot_cycle_phi,
    num_frames: int,
    human_period_s,
    robot_period_s,
    frame_rate_hz,
    alpha_s,
    cycle_frames=None,
):
    """The robot cycle warped onto human frames: r_phi(t P / tau + alpha) for t = 0..T-1 (Eq. 4).

    ``similarity(human_phi, warp_cycle(...))`` is Eq. 2 with the period and phase of the
    demonstration (the S_m of Sec. 4.2).

    Args:
      robot_cycle_phi: [Pf_max, N, 3] one robot cycle (see :func:`sample_cycle`).
      num_frames: static int T, number of human frames.
      human_period_s: [] tau, the human period (s). robot_period_s: [] P (s).
      frame_rate_hz: [] human frame rate (Hz). alpha_s: [] phase (s of robot time).
      cycle_frames: optional int [] valid frames of the cycle.
    Returns:
      [T, N, 3] robot postures aligned frame by frame with the human window.
    """
    robot_cycle_phi = jnp.asarray(robot_cycle_phi)
    dtype = _float_dtype(robot_cycle_phi)
    t_h = jnp.arange(num_frames, dtype=dtype) / frame_rate_hz
    times = t_h * robot_period_s / human_period_s + alpha_s
    return sample_cycle(robot_cycle_phi, times, robot_period_s, cycle_frames)


@_jit(("num_alpha",))
def phase(
    human_phi,
    robot_cycle_phi,
    human_period_s,
    robot_period_s,
    frame_rate_hz,
    num_alpha: int,
    *,
    mask=None,
    cycle_frames=None,
):
    """Phase alpha_m of a periodic demonstration against one robot cycle (Eq. 4).

    S(alpha) = 1/(N T) sum_t sum_i h_phi_i(t) . r_phi_i(t P / tau + alpha), t in seconds of human
    time (frame / frame_rate_hz); the robot cycle is time-warped so that one human period tau
    covers one robot period P (the paper prints tau / P, the inverse map), sampled by
    :func:`sample_cycle` (linear interpolation, wrap-around). alpha runs over the grid
    alpha_k = k P / num_alpha, k = 0..num_alpha-1; alpha_m = argmax S, refined by a parabola
    through the neighbouring grid values (circularly).

    Args:
      human_phi: [T, N, 3] human window (a few cycles is best).
      robot_cycle_phi: [Pf_max, N, 3] one closed robot cycle, frame k at robot time k P / Pf.
      human_period_s: [] tau (s), e.g. from :func:`period`. NaN gives NaN results.
      robot_period_s: [] P (s).
      frame_rate_hz: [] human frame rate (Hz).
      num_alpha: static int, size of the alpha grid.
      mask: optional [T] valid human frames.
      cycle_frames: optional int [], valid frames of the cycle (for padded, vmapped repertoires).
    Returns:
      :class:`Phase` (alpha_s in [0, P), alpha_frac in [0, 1), s_alpha [num_alpha], the grid,
      s_max).
    """
    human_phi, robot_cycle_phi, dtype = _human_robot(human_phi, robot_cycle_phi, "robot_cycle_phi")
    if num_alpha < 1:
        raise ValueError(f"num_alpha must be >= 1, got {num_alpha}")
    num_frames = human_phi.shape[0]
    m = _as_mask(mask, num_frames, dtype)
    big_p = jnp.asarray(robot_period_s, dtype)
    length = robot_cycle_phi.shape[0] if cycle_frames is None else jnp.asarray(cycle_frames)
    t_h = jnp.arange(num_frames, dtype=dtype) / jnp.asarray(frame_rate_hz, dtype)
    base = t_h * big_p / jnp.asarray(human_period_s, dtype)
    fracs = jnp.arange(num_alpha, dtype=dtype) / num_alpha
    alphas = fracs * big_p
    length_f = jnp.asarray(length, dtype)

    def s_at(alpha):
        u = (base + alpha) / big_p * length_f
        return masked_similarity(human_phi, _sample_wrapped(robot_cycle_phi, u, length), m)

    s = jax.vmap(s_at)(alphas)
    k = jnp.argmax(s)
    frac = circular_parabola_frac(s, k, num_alpha)
    frac = jnp.where(frac >= 1.0, 0.0, frac)
    bad = ~jnp.isfinite(s[k])
    frac = jnp.where(bad, jnp.nan, frac)
    return Phase(frac * big_p, frac, s, alphas, jnp.max(s))


def circular_parabola_frac(row, k, num: int):
    """Sub-grid argmax of ``row`` [num], a circular grid (``num`` is static): the parabola through
    ``row`` at k - 1, k, k + 1 (wrapped), its vertex clipped to k +- 0.5 (k itself where the three
    do not curve down, or for fewer than 3 cells), as a fraction (k + delta) / num in [0, 1]
    (mod 1; rounding may give exactly 1.0: :func:`phase` maps it to 0)."""
    y0 = row[jnp.mod(k - 1, num)]
    y1 = row[k]
    y2 = row[jnp.mod(k + 1, num)]
    den = y0 - 2.0 * y1 + y2
    if num >= 3:
        delta = jnp.where(den < 0, 0.5 * (y0 - y2) / jnp.where(den < 0, den, -1.0), 0.0)
        delta = jnp.clip(delta, -0.5, 0.5)
    else:
        delta = jnp.zeros_like(y1)
    return jnp.mod((k.astype(y1.dtype) + delta) / num, 1.0)
