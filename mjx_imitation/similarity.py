"""Similarity, autocorrelation, period and phase of link-posture sequences (paper Sec. 3.2-3.3).

Everything here works on link postures ``phi`` from :func:`mjx_imitation.skeleton.link_postures`
(Eq. 1): arrays ``[T, N, 3]`` of unit vectors (dimensionless), T frames, N links (11). Every
function handles ONE example and is pure and jitted; batch with ``jax.vmap`` (over windows of a
recording, over the motions of the repertoire, or both). Sizes that set array shapes (maximum lag,
grid sizes, period search range) are static Python numbers; everything else may be traced.
Defaults are filled in before the call reaches ``jax.jit`` (so giving a keyword its default
value does not compile again); the bare jitted function is ``fn.jitted``.

Equations (paper numbering):

* Eq. 2, :func:`similarity`:  S = 1/(N T) sum_t sum_i  h_phi_i(t) . r_phi_i(t)
* Eq. 3, :func:`autocorrelation`:  G(tau) = 1/(N T) sum_t sum_i  phi_i(t) . phi_i(t + tau)
  (here 1/T is 1/(number of valid pairs at lag tau))
* Eq. 3 + "first local maximum after tau = 0", :func:`period` (on the centred variant
  :func:`centred_autocorrelation`, see below)
* Eq. 4, :func:`phase`:  S(alpha) = 1/(N T) sum_t sum_i  h_phi_i(t) . r_phi_i(t P / tau + alpha)
* no equation in the paper, :func:`aligned_similarity`: Eq. 2 after a small search over the
  speed and the time offset of the robot motion, for motions that are not periodic (a bow).

Rules chosen here (the paper does not settle them):

* Masks. Every function takes an optional ``mask[T]`` (bool or 0/1) of valid human frames, for
  windows padded to a common length. Means are over valid frames only; an autocorrelation lag is
  divided by the number of valid frame PAIRS (t, t + tau), so each lag is an unbiased mean.
* Centring. Eq. 3 as printed (:func:`autocorrelation`) is dominated by the mean posture: a person
  standing still has G(tau) ~ 1 at every lag and its "first local maximum" is a noise bump. The
  period detector therefore uses :func:`centred_autocorrelation`: the per-link mean posture
  (over the valid frames of the window) is subtracted before correlating and the result is
  divided by its lag-0 value, so rho(0) = 1 and rho(tau) is a correlation coefficient of the
  oscillating part (about 1 at the period of a clean periodic motion, about 0 for noise).
* Smoothing. Before peak picking rho is smoothed over lags with a Gaussian of ``smooth_s``
  seconds (rho is even, so it is mirrored at lag 0).
* Peak rule (half-cycle guard). Candidates are local maxima of the smoothed rho within
  [min_period_s, max_period_s] whose prominence is at least ``min_prominence`` (height above the
  higher of the lowest points between the peak and the nearest higher point on each side; a side
  that runs into the end of the usable lags without a higher point is left out, so a true peak
  near max_period_s is kept while a wiggle on a rising slope is not). The period is the
  FIRST candidate whose height is within the fraction ``harmonic_ratio`` of the highest candidate
  (``y >= best - (1 - harmonic_ratio) |best|``). A half-stride bump (rho(P/2) well below rho(P))
  is thus skipped, while multiples of the period (rho(2P) ~ rho(P)) lose to the first one. The
  lag is refined by a parabola through the three smoothed values around the peak. ``strength`` is
  the unsmoothed rho at that lag; the period is NaN when no candidate exists or the strength is
  below ``min_strength``.
* Warp direction of Eq. 4. A human cycle of period tau (s) must cover one robot cycle of period
  P (s): human time t (s) is compared with robot time t P / tau + alpha. (The paper prints
  tau / P t, which is the inverse map, robot time -> human time.) alpha is the robot time (s,
  in [0, P)) that matches human frame 0 of the window.
* Interpolation. Robot postures between frames are linearly interpolated and renormalised to
  unit length (nlerp), so interpolated postures stay unit vectors; a zero vector stays zero.
  Periodic robot cycles wrap around, non-periodic motions hold their first / last posture.

Precision: all arithmetic is in the dtype of the inputs (float32 normally). Dot products are
elementwise products and sums; the two matrix products (the Gram matrix of the autocorrelation,
the smoothing of rho) ask for ``Precision.HIGHEST`` so that GPUs do not silently use TF32.
"""

from __future__ import annotations

import functools
import inspect
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation.errors import ConfigError, RecordingTooShortError

__all__ = [
    "Alignment",
    "Period",
    "Phase",
    "aligned_similarity",
    "autocorrelation",
    "centred_autocorrelation",
    "period",
    "phase",
    "pick_period",
    "sample_cycle",
    "similarity",
    "warp_cycle",
]

_EPS = 1e-9
# Below this mean squared deviation from the mean posture (per link, dimensionless) a window is
# treated as motionless: its centred autocorrelation is all zeros and it has no period.
_MIN_VARIANCE = 1e-8
_HIGHEST = jax.lax.Precision.HIGHEST


class Period(NamedTuple):
    """Result of :func:`period` (unpacks as ``period_s, strength``).

    Attributes:
      period_s: [] the cycle period tau_m in seconds, sub-frame (parabolic refinement); NaN when
        the window has no period (no candidate peak, or ``strength < min_strength``).
      strength: [] the centred autocorrelation rho (unsmoothed, interpolated at the refined lag)
        at the chosen peak, a correlation coefficient (about 1: clean periodic motion; about 0:
        none). It is given even when the period is NaN for being weak; 0 when there was no
        candidate peak at all.
    """

    period_s: jax.Array
    strength: jax.Array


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


class Alignment(NamedTuple):
    """Result of :func:`aligned_similarity`.

    Attributes:
      similarity: [] the best Eq. 2 similarity over the grid.
      speed: [] robot seconds per human second at the best cell (0.5: the human moves at half the
        robot's pace).
      offset_s: [] robot time (s) matched to human frame 0 at the best cell.
      s_grid: [num_speeds, num_offsets] similarity of every cell.
      speeds: [num_speeds] the speed grid.
      offsets_s: [num_speeds, num_offsets] the offset of every cell (s of robot time).
    """

    similarity: jax.Array
    speed: jax.Array
    offset_s: jax.Array
    s_grid: jax.Array
    speeds: jax.Array
    offsets_s: jax.Array


# ----------------------------------------------------------------------------------------------
# helpers (trace-time checks and un-jitted building blocks)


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


def _safe_normalize(v):
    norm = jnp.linalg.norm(v, axis=-1, keepdims=True)
    return v / jnp.maximum(norm, _EPS)


def _masked_similarity(human_phi, robot_phi, m):
    """Eq. 2 with frame weights m[T]; NaN when no frame is valid."""
    # elementwise product and sum, not einsum: a dot_general could run in TF32 on GPUs.
    per_frame = jnp.sum(human_phi * robot_phi, axis=(1, 2)) / human_phi.shape[1]
    count = jnp.sum(m)
    total = jnp.sum(per_frame * m)
    return jnp.where(count > 0, total / jnp.maximum(count, 1), jnp.nan)


def _lag_sums(x, m, max_lag: int):
    """sum_t x(t).x(t+tau) and the number of valid pairs, for tau = 0..max_lag.

    x: [T, C] (already multiplied by the mask); m: [T]. Uses the Gram matrix x x^T (O(T^2 C)
    flops, O(T^2) memory per example) and reads its first ``max_lag + 1`` diagonals.
    """
    num_frames = x.shape[0]
    gram = jnp.matmul(x, x.T, precision=_HIGHEST)
    t = jnp.arange(num_frames)[None, :]
    s = t + jnp.arange(max_lag + 1)[:, None]
    valid = s < num_frames
    sc = jnp.minimum(s, num_frames - 1)
    sums = jnp.sum(jnp.where(valid, gram[t, sc], 0.0), axis=1)
    counts = jnp.sum(jnp.where(valid, m[t] * m[sc], 0.0), axis=1)
    return sums, counts


def _centred_rho(phi, m, max_lag: int):
    """Centred, lag-0-normalised autocorrelation rho[max_lag+1] and valid-pair counts."""
    num_links = phi.shape[1]
    count = jnp.sum(m)
    mean = jnp.sum(m[:, None, None] * phi, axis=0) / jnp.maximum(count, 1)
    x = ((phi - mean) * m[:, None, None]).reshape(phi.shape[0], -1)
    sums, counts = _lag_sums(x, m, max_lag)
    g = sums / (num_links * jnp.maximum(counts, 1))
    g0 = g[0]
    rho = jnp.where(g0 > _MIN_VARIANCE, g / jnp.where(g0 > _MIN_VARIANCE, g0, 1.0), 0.0)
    rho = jnp.where(counts > 0, rho, 0.0)
    return rho, counts


def _search_lags(frame_rate_hz: float, min_period_s: float, max_period_s: float):
    if not frame_rate_hz > 0:
        raise ConfigError(f"frame_rate_hz must be > 0, got {frame_rate_hz}")
    if not 0 < min_period_s < max_period_s:
        raise ConfigError(
            f"need 0 < min_period_s < max_period_s, got {min_period_s} and {max_period_s}"
        )
    lo = max(1, math.ceil(min_period_s * frame_rate_hz - 1e-6))
    hi = math.floor(max_period_s * frame_rate_hz + 1e-6)
    if hi < lo:
        raise ConfigError(
            f"period range [{min_period_s}, {max_period_s}] s holds no whole lag at "
            f"{frame_rate_hz} Hz"
        )
    return lo, hi


def _gaussian_kernel(smooth_s: float, frame_rate_hz: float):
    sigma = smooth_s * frame_rate_hz
    if sigma < 0.25:
        return 0, np.ones((1,))
    half = int(math.ceil(3.0 * sigma))
    k = np.arange(-half, half + 1, dtype=np.float64)
    w = np.exp(-0.5 * (k / sigma) ** 2)
    return half, w / w.sum()


def _pick_period(
    rho,
    usable,
    *,
    frame_rate_hz: float,
    min_period_s: float,
    max_period_s: float,
    smooth_s: float,
    min_prominence,
    harmonic_ratio,
    min_strength,
):
    """Peak rule of :func:`pick_period` (un-jitted, for use inside other jitted functions)."""
    dtype = rho.dtype
    num_lags = rho.shape[0]
    lo, hi = _search_lags(frame_rate_hz, min_period_s, max_period_s)
    lags = jnp.arange(num_lags)
    # usable lags form a prefix [0, last]; beyond it hold the last usable value.
    last = num_lags - 1 - jnp.argmax(usable[::-1])
    rho = jnp.where(usable, rho, rho[last])

    half, kernel = _gaussian_kernel(smooth_s, frame_rate_hz)
    if half > 0:
        # static [L+1, L+1] smoothing matrix: Gaussian, mirrored at lag 0 (rho is even), edge
        # value held beyond the last lag.
        idx = np.minimum(np.abs(np.arange(num_lags)[:, None] + np.arange(-half, half + 1)),
                         num_lags - 1)
        smooth = np.zeros((num_lags, num_lags))
        np.add.at(smooth, (np.repeat(np.arange(num_lags), 2 * half + 1), idx.ravel()),
                  np.tile(kernel, num_lags))
        y = jnp.matmul(jnp.asarray(smooth, dtype), rho, precision=_HIGHEST)
    else:
        y = rho

    left = jnp.concatenate([y[:1], y[:-1]])
    right = jnp.concatenate([y[1:], y[-1:]])
    in_range = (lags >= lo) & (lags <= hi) & (lags + 1 <= last)
    is_peak = (y >= left) & (y > right) & in_range

    # Prominence: height above the higher of the two bases, each the lowest point between the
    # peak and the nearest higher point on that side. On the right, when no higher usable point
    # exists the side is left out (the search range ended, not the peak).
    j = lags[None, :]
    k = lags[:, None]
    yj = y[None, :]
    ok_j = j <= last
    higher = (yj > y[:, None]) & ok_j
    big = num_lags + 1
    r_first = jnp.min(jnp.where(higher & (j > k), j, big), axis=1)
    has_right = r_first < big
    right_base = jnp.min(
        jnp.where((j > k) & (j < r_first[:, None]) & ok_j, yj, jnp.inf), axis=1
    )
    l_last = jnp.max(jnp.where(higher & (j < k), j, -1), axis=1)
    left_base = jnp.min(jnp.where((j < k) & (j > l_last[:, None]), yj, jnp.inf), axis=1)
    base = jnp.where(has_right, jnp.maximum(left_base, right_base), left_base)
    prominence = y - base

    cand = is_peak & (prominence >= min_prominence)
    best = jnp.max(jnp.where(cand, y, -jnp.inf))
    threshold = best - (1.0 - harmonic_ratio) * jnp.abs(best)
    qual = cand & (y >= threshold)
    found = jnp.any(qual)
    kk = jnp.argmax(qual)

    y0 = y[jnp.maximum(kk - 1, 0)]
    y1 = y[kk]
    y2 = y[jnp.minimum(kk + 1, num_lags - 1)]
    den = y0 - 2.0 * y1 + y2
    delta = jnp.where(den < 0, 0.5 * (y0 - y2) / jnp.where(den < 0, den, -1.0), 0.0)
    delta = jnp.clip(delta, -0.5, 0.5)
    lag = kk.astype(dtype) + delta.astype(dtype)
    # strength: the UNsmoothed rho at the refined lag (quadratic interpolation), so that a clean
    # periodic motion reads ~1 whatever the smoothing.
    r0 = rho[jnp.maximum(kk - 1, 0)]
    r1 = rho[kk]
    r2 = rho[jnp.minimum(kk + 1, num_lags - 1)]
    at_peak = r1 + 0.5 * delta * (r2 - r0) + 0.5 * delta**2 * (r2 - 2.0 * r1 + r0)
    strength = jnp.where(found, at_peak, 0.0).astype(dtype)
    period_s = jnp.where(found & (strength >= min_strength), lag / frame_rate_hz, jnp.nan)
    return Period(period_s.astype(dtype), strength)


def _sample_wrapped(cycle_phi, u, length):
    """Cycle postures at fractional frames u[...] (wrap-around modulo ``length``), nlerp."""
    u0 = jnp.floor(u)
    w = (u - u0)[..., None, None]
    i0 = jnp.mod(u0.astype(jnp.int32), length)
    i1 = jnp.mod(i0 + 1, length)
    v = (1.0 - w) * cycle_phi[i0] + w * cycle_phi[i1]
    return _safe_normalize(v)


def _sample_clamped(phi, u, length):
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


# ----------------------------------------------------------------------------------------------
# Eq. 2


@_jit()
def similarity(human_phi, robot_phi, mask=None):
    """Similarity of two link-posture sequences (Eq. 2).

    S = 1/(N T) sum_{t=1..T} sum_{i=1..N} h_phi_i(t) . r_phi_i(t), with the mean over t taken
    over valid frames only when ``mask`` is given.

    Args:
      human_phi: [T, N, 3] unit link postures of the demonstrator (dimensionless).
      robot_phi: [T, N, 3] unit link postures of the robot, frame-aligned with ``human_phi``.
      mask: optional [T] bool / 0-1 weights of valid frames (padding = 0).
    Returns:
      [] S in [-1, 1] (1: identical postures, -1: opposite); NaN when no frame is valid.
    """
    human_phi = jnp.asarray(human_phi)
    robot_phi = jnp.asarray(robot_phi)
    _check_phi("human_phi", human_phi)
    if robot_phi.shape != human_phi.shape:
        raise ValueError(
            f"robot_phi shape {tuple(robot_phi.shape)} != human_phi shape {tuple(human_phi.shape)}"
        )
    dtype = _float_dtype(human_phi, robot_phi)
    m = _as_mask(mask, human_phi.shape[0], dtype)
    return _masked_similarity(human_phi.astype(dtype), robot_phi.astype(dtype), m)


# ----------------------------------------------------------------------------------------------
# Eq. 3


@_jit(("max_lag",))
def autocorrelation(phi, max_lag: int, mask=None):
    """Autocorrelation of a link-posture sequence, as printed in the paper (Eq. 3), unbiased.

    G(tau) = 1/N sum_i  mean_t phi_i(t) . phi_i(t + tau), the mean over the valid pairs
    (t, t + tau) with both frames inside the window and valid in ``mask``; so every lag is an
    unbiased mean (the paper divides by T, which shrinks long lags). Not centred: the mean
    posture dominates (a motionless person has G = 1 at every lag); see
    :func:`centred_autocorrelation` for the variant used to find periods.

    Args:
      phi: [T, N, 3] unit link postures.
      max_lag: static int, largest lag in frames, 0 <= max_lag < T.
      mask: optional [T] valid frames.
    Returns:
      [max_lag + 1] G(tau) for tau = 0..max_lag frames (dimensionless, G(0) = 1 for unit
      vectors); NaN at lags without any valid pair.
    """
    phi = jnp.asarray(phi)
    _check_phi("phi", phi)
    num_frames, num_links = phi.shape[0], phi.shape[1]
    if not 0 <= max_lag < num_frames:
        raise ValueError(f"max_lag must be in [0, {num_frames - 1}] for T = {num_frames}")
    dtype = _float_dtype(phi)
    phi = phi.astype(dtype)
    m = _as_mask(mask, num_frames, dtype)
    x = (phi * m[:, None, None]).reshape(num_frames, -1)
    sums, counts = _lag_sums(x, m, max_lag)
    return jnp.where(counts > 0, sums / (num_links * jnp.maximum(counts, 1)), jnp.nan)


@_jit(("max_lag",))
def centred_autocorrelation(phi, max_lag: int, mask=None):
    """Centred, normalised autocorrelation (Eq. 3 of the oscillating part), for period detection.

    With c_i = mean over valid t of phi_i(t) (the mean posture of link i, not renormalised),
    Gc(tau) = 1/N sum_i mean_t (phi_i(t) - c_i) . (phi_i(t + tau) - c_i) over valid pairs, and
    rho(tau) = Gc(tau) / Gc(0). rho(0) = 1; rho(P) ~ 1 at the period of a clean periodic motion;
    rho ~ 0 for noise. A motionless window (Gc(0) <= 1e-8) gives all zeros.

    Args:
      phi: [T, N, 3] unit link postures.
      max_lag: static int, 0 <= max_lag < T.
      mask: optional [T] valid frames.
    Returns:
      [max_lag + 1] rho(tau), tau = 0..max_lag frames (0 where no valid pair).
    """
    phi = jnp.asarray(phi)
    _check_phi("phi", phi)
    num_frames = phi.shape[0]
    if not 0 <= max_lag < num_frames:
        raise ValueError(f"max_lag must be in [0, {num_frames - 1}] for T = {num_frames}")
    dtype = _float_dtype(phi)
    m = _as_mask(mask, num_frames, dtype)
    rho, _ = _centred_rho(phi.astype(dtype), m, max_lag)
    return rho


_PERIOD_STATIC = ("frame_rate_hz", "min_period_s", "max_period_s", "smooth_s")


@_jit(_PERIOD_STATIC)
def pick_period(
    rho,
    usable=None,
    *,
    frame_rate_hz: float,
    min_period_s: float,
    max_period_s: float,
    smooth_s: float = 0.05,
    min_prominence=0.1,
    harmonic_ratio=0.8,
    min_strength=0.5,
):
    """The period tau_m from a centred, normalised autocorrelation (Eq. 3 peak rule).

    Smooths rho with a Gaussian of ``smooth_s`` s, takes local maxima in
    [min_period_s, max_period_s] with prominence >= ``min_prominence``, and returns the first of
    them whose height is >= best - (1 - harmonic_ratio) |best| (best: the highest of them),
    refined by a parabola. ``strength`` is the unsmoothed rho interpolated at the refined lag,
    and the period is NaN when it is below ``min_strength``. See the module docstring for why.

    Args:
      rho: [L + 1] rho(tau) for tau = 0..L frames, e.g. from :func:`centred_autocorrelation`.
      usable: optional [L + 1] bool, lags allowed (a prefix); default all.
      frame_rate_hz, min_period_s, max_period_s, smooth_s: static floats (Hz, s, s, s).
      min_prominence, harmonic_ratio, min_strength: floats in rho units / fraction / rho units.
    Returns:
      :class:`Period` (period_s [] s or NaN, strength []).
    """
    rho = jnp.asarray(rho)
    if rho.ndim != 1:
        raise ValueError(f"rho must have shape [L + 1], got {tuple(rho.shape)}")
    dtype = _float_dtype(rho)
    if usable is None:
        usable = jnp.ones(rho.shape, bool)
    return _pick_period(
        rho.astype(dtype),
        jnp.asarray(usable, bool),
        frame_rate_hz=frame_rate_hz,
        min_period_s=min_period_s,
        max_period_s=max_period_s,
        smooth_s=smooth_s,
        min_prominence=min_prominence,
        harmonic_ratio=harmonic_ratio,
        min_strength=min_strength,
    )


@_jit(_PERIOD_STATIC)
def period(
    phi,
    mask=None,
    *,
    frame_rate_hz: float,
    min_period_s: float,
    max_period_s: float,
    smooth_s: float = 0.05,
    min_prominence=0.1,
    harmonic_ratio=0.8,
    min_strength=0.5,
):
    """Cycle period tau_m of a window of link postures (Sec. 3.3, Eq. 3), robust version.

    tau_m is "the first local maximum of G after tau = 0", computed on the centred, normalised
    autocorrelation rho (:func:`centred_autocorrelation`) with the peak rule of
    :func:`pick_period` (Gaussian smoothing, prominence, half-cycle guard, parabolic refinement).
    A lag tau is only used when the window holds at least tau valid pairs (t, t + tau), i.e.
    about two cycles of valid frames: a window of T valid frames can find periods up to T / 2.

    Args:
      phi: [T, N, 3] unit link postures of one window.
      mask: optional [T] valid frames.
      frame_rate_hz: static float, frames per second of ``phi``.
      min_period_s, max_period_s: static floats, the search range (s). The maximum lag computed
        is max_period_s * frame_rate_hz plus the smoothing half-width (capped at T - 1).
      smooth_s: static float, Gaussian sigma over lags (s); < 0.25 frame means no smoothing.
      min_prominence: peaks of rho less prominent than this are ignored (rho units).
      harmonic_ratio: the half-cycle guard, see :func:`pick_period` (0..1; 1 = global maximum).
      min_strength: minimum rho at the peak for the window to count as periodic.
    Returns:
      :class:`Period`: period_s [] seconds (NaN: not periodic) and strength [] (rho at peak,
      unsmoothed).
    Raises:
      RecordingTooShortError (at trace time): T < 2 * min_period_s * frame_rate_hz + 2.
    """
    phi = jnp.asarray(phi)
    _check_phi("phi", phi)
    num_frames = phi.shape[0]
    lo, hi = _search_lags(frame_rate_hz, min_period_s, max_period_s)
    if num_frames < 2 * lo + 2:
        raise RecordingTooShortError(
            f"a window of {num_frames} frames at {frame_rate_hz} Hz cannot hold two cycles of "
            f"min_period_s = {min_period_s} s (needs >= {2 * lo + 2} frames)"
        )
    half, _ = _gaussian_kernel(smooth_s, frame_rate_hz)
    max_lag = min(num_frames - 1, hi + 1 + half)
    dtype = _float_dtype(phi)
    m = _as_mask(mask, num_frames, dtype)
    rho, counts = _centred_rho(phi.astype(dtype), m, max_lag)
    lags = jnp.arange(max_lag + 1)
    usable = (counts >= jnp.maximum(lags, 1)) & (counts > 0)
    return _pick_period(
        rho,
        usable,
        frame_rate_hz=frame_rate_hz,
        min_period_s=min_period_s,
        max_period_s=max_period_s,
        smooth_s=smooth_s,
        min_prominence=min_prominence,
        harmonic_ratio=harmonic_ratio,
        min_strength=min_strength,
    )


# ----------------------------------------------------------------------------------------------
# Eq. 4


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
    human_phi = jnp.asarray(human_phi)
    robot_cycle_phi = jnp.asarray(robot_cycle_phi)
    _check_phi("human_phi", human_phi)
    _check_phi("robot_cycle_phi", robot_cycle_phi)
    if human_phi.shape[1] != robot_cycle_phi.shape[1]:
        raise ValueError("human_phi and robot_cycle_phi must have the same number of links")
    if num_alpha < 1:
        raise ValueError(f"num_alpha must be >= 1, got {num_alpha}")
    num_frames = human_phi.shape[0]
    dtype = _float_dtype(human_phi, robot_cycle_phi)
    human_phi = human_phi.astype(dtype)
    robot_cycle_phi = robot_cycle_phi.astype(dtype)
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
        return _masked_similarity(human_phi, _sample_wrapped(robot_cycle_phi, u, length), m)

    s = jax.vmap(s_at)(alphas)
    k = jnp.argmax(s)
    frac = _circular_parabola_frac(s, k, num_alpha)
    frac = jnp.where(frac >= 1.0, 0.0, frac)
    bad = ~jnp.isfinite(s[k])
    frac = jnp.where(bad, jnp.nan, frac)
    return Phase(frac * big_p, frac, s, alphas, jnp.max(s))


def _circular_parabola_frac(row, k, num: int):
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


# ----------------------------------------------------------------------------------------------
# non-periodic motions


_ALIGN_STATIC = ("num_speeds", "num_offsets", "min_speed", "max_speed")


@_jit(_ALIGN_STATIC)
def aligned_similarity(
    human_phi,
    robot_phi,
    *,
    frame_rate_hz,
    robot_frame_rate_hz=None,
    num_speeds: int = 9,
    num_offsets: int = 33,
    min_speed: float = 0.5,
    max_speed: float = 2.0,
    mask=None,
    robot_length=None,
):
    """Eq. 2 between a human window and a NON-periodic robot motion, best over speed and offset.

    Human frame t (time t_h = t / frame_rate_hz s) is compared with the robot posture at robot
    time offset + speed * t_h (linear interpolation, renormalised; before its start / after its
    end the robot holds its first / last posture, e.g. standing before and after a bow). The grid
    is static: ``num_speeds`` speeds spaced geometrically in [min_speed, max_speed] (one speed:
    sqrt(min_speed * max_speed)), and for each speed ``num_offsets`` offsets that put the centre
    of the window's valid frames at evenly spaced robot times from the start to the end of the
    robot motion (one offset: its middle). S is the masked Eq. 2 mean; the result is the best
    cell. Cost: num_speeds * num_offsets * T * N dot products per example.

    Args:
      human_phi: [T, N, 3] human window.
      robot_phi: [R, N, 3] robot motion (frames beyond ``robot_length`` ignored).
      frame_rate_hz: [] human frame rate (Hz).
      robot_frame_rate_hz: [] robot frame rate (Hz); default the human one.
      num_speeds, num_offsets: static ints, grid sizes.
      min_speed, max_speed: static floats, robot seconds per human second.
      mask: optional [T] valid human frames.
      robot_length: optional int [] valid robot frames (for padded, vmapped repertoires).
    Returns:
      :class:`Alignment` (similarity, speed, offset_s, s_grid, speeds, offsets_s).
    """
    human_phi = jnp.asarray(human_phi)
    robot_phi = jnp.asarray(robot_phi)
    _check_phi("human_phi", human_phi)
    _check_phi("robot_phi", robot_phi)
    if human_phi.shape[1] != robot_phi.shape[1]:
        raise ValueError("human_phi and robot_phi must have the same number of links")
    if num_speeds < 1 or num_offsets < 1:
        raise ValueError("num_speeds and num_offsets must be >= 1")
    if not 0 < min_speed <= max_speed:
        raise ValueError(f"need 0 < min_speed <= max_speed, got {min_speed}, {max_speed}")
    num_frames = human_phi.shape[0]
    dtype = _float_dtype(human_phi, robot_phi)
    human_phi = human_phi.astype(dtype)
    robot_phi = robot_phi.astype(dtype)
    m = _as_mask(mask, num_frames, dtype)
    fs_h = jnp.asarray(frame_rate_hz, dtype)
    fs_r = fs_h if robot_frame_rate_hz is None else jnp.asarray(robot_frame_rate_hz, dtype)
    length = robot_phi.shape[0] if robot_length is None else jnp.asarray(robot_length)
    length_f = jnp.asarray(length, dtype)

    if num_speeds == 1:
        speeds_np = np.array([math.sqrt(min_speed * max_speed)])
    else:
        speeds_np = np.geomspace(min_speed, max_speed, num_speeds)
    offs_np = np.array([0.5]) if num_offsets == 1 else np.linspace(0.0, 1.0, num_offsets)
    speeds = jnp.asarray(speeds_np, dtype)
    t_h = jnp.arange(num_frames, dtype=dtype) / fs_h
    t_centre = jnp.sum(m * t_h) / jnp.maximum(jnp.sum(m), 1)
    centres = jnp.asarray(offs_np, dtype) * (length_f - 1) / fs_r
    offsets = centres[None, :] - speeds[:, None] * t_centre

    def s_at(speed, offset):
        u = (offset + speed * t_h) * fs_r
        return _masked_similarity(human_phi, _sample_clamped(robot_phi, u, length), m)

    grid = jax.vmap(lambda sp, offs: jax.vmap(lambda o: s_at(sp, o))(offs))(speeds, offsets)
    best = jnp.argmax(grid)
    bi, bj = best // num_offsets, best % num_offsets
    return Alignment(grid[bi, bj], speeds[bi], offsets[bi, bj], grid, speeds, offsets)
