"""Eq. 3: the autocorrelation G(tau) of a link-posture sequence, its centred variant, and the
period tau_m at its first local maximum after tau = 0."""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation.errors import ConfigError, RecordingTooShortError
from mjx_imitation.similarity.common import _HIGHEST, _MIN_VARIANCE, _as_mask, _check_phi, _float_dtype, _jit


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


def gaussian_kernel(smooth_s: float, frame_rate_hz: float):
    """(half width in frames, normalised weights [2 half + 1]) of the Gaussian that smooths rho over
    lags (standard deviation ``smooth_s`` seconds at ``frame_rate_hz``); (0, [1]) below a quarter
    frame. The segmentation smooths its per-frame scores with the same kernel."""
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

    half, kernel = gaussian_kernel(smooth_s, frame_rate_hz)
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
    half, _ = gaussian_kernel(smooth_s, frame_rate_hz)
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
