"""Similarity, autocorrelation, period and phase of link-posture sequences (paper Sec. 3.2-3.3).

One module per equation: :mod:`~mjx_imitation.similarity.posture` (Eq. 2),
:mod:`~mjx_imitation.similarity.period` (Eq. 3), :mod:`~mjx_imitation.similarity.phase` (Eq. 4),
:mod:`~mjx_imitation.similarity.aligned` (Eq. 2 for motions that are not periodic), sharing
:mod:`~mjx_imitation.similarity.common`; this package re-exports their public names.
:mod:`~mjx_imitation.similarity.kinds` holds :data:`KINDS`, the registry of the kinds of S_m a
training trial measures (``posture``, ``motion``, and any kind a user registers).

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

from mjx_imitation.similarity.aligned import Alignment, aligned_similarity
from mjx_imitation.similarity.common import masked_similarity, sample_clamped
from mjx_imitation.similarity.kinds import KINDS, SimilarityKind
from mjx_imitation.similarity.period import (Period, autocorrelation, centred_autocorrelation, gaussian_kernel, period,
                                            pick_period)
from mjx_imitation.similarity.phase import Phase, circular_parabola_frac, phase, sample_cycle, warp_cycle
from mjx_imitation.similarity.posture import similarity

__all__ = [
    "KINDS",
    "Alignment",
    "Period",
    "Phase",
    "SimilarityKind",
    "aligned_similarity",
    "autocorrelation",
    "centred_autocorrelation",
    "circular_parabola_frac",
    "gaussian_kernel",
    "masked_similarity",
    "period",
    "phase",
    "pick_period",
    "sample_clamped",
    "sample_cycle",
    "similarity",
    "warp_cycle",
]
