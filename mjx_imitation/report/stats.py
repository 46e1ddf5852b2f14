"""The statistics of the learning report (pure maths, numpy and scipy.stats).

Means and sample standard deviations over the finite values, Student-t intervals of the mean,
Welch's t-test, Spearman's rank correlation (one-sided, rho < 0) and the ±1 standard deviation
bands of the learning curves, clipped to a quantity's valid range. scipy is imported inside the
functions that use it.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

__all__ = ["t_interval", "welch", "band"]


def _finite(values) -> np.ndarray:
    v = np.asarray(values, float).ravel()
    return v[np.isfinite(v)]


def _nanmean(a, axis=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(a, axis=axis)


def _mean_std(values) -> tuple[float, float, int]:
    """(mean, sample std (ddof 1; NaN for one value), count) over the finite values."""
    v = _finite(values)
    if v.size == 0:
        return math.nan, math.nan, 0
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else math.nan, int(v.size)


def t_interval(values, confidence: float = 0.95) -> tuple[float, float, int]:
    """(mean, half-width of the Student-t confidence interval of the mean, count) over the finite
    values; the half-width is NaN with fewer than 2 values."""
    from scipy import stats

    m, s, n = _mean_std(values)
    if n < 2:
        return m, math.nan, n
    return m, float(stats.t.ppf(0.5 + confidence / 2, n - 1) * s / math.sqrt(n)), n


def welch(a, b) -> float:
    """Welch's two-sided t-test p-value of two samples' means (NaN: fewer than 2 finite values in
    either, or both constant)."""
    from scipy import stats

    a, b = _finite(a), _finite(b)
    if a.size < 2 or b.size < 2 or (np.ptp(a) == 0 and np.ptp(b) == 0):
        return math.nan
    with warnings.catch_warnings():  # nearly constant samples: scipy warns, the p is still defined
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def _spearman_lower(x, y) -> tuple[float, float]:
    """Spearman's rho and its one-sided p-value for rho < 0 (NaN when either is constant)."""
    from scipy import stats

    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan, math.nan
    res = stats.spearmanr(x, y, alternative="less")
    return float(res.statistic), float(res.pvalue)


def band(values, lower: float | None = None, upper: float | None = None):
    """(mean, lo, hi), each [n], of values [runs, n]: the mean over runs ± one sample standard
    deviation, clipped to [lower, upper] (None: open). NaNs are left out; one run: lo = hi = mean."""
    v = np.asarray(values, float)
    m = _nanmean(v, axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s = np.nanstd(v, axis=0, ddof=1) if v.shape[0] > 1 else np.zeros_like(m)
    s = np.where(np.isfinite(s), s, 0.0)
    lo, hi = m - s, m + s
    if lower is not None:
        lo, hi, m = np.maximum(lo, lower), np.maximum(hi, lower), np.maximum(m, lower)
    if upper is not None:
        lo, hi, m = np.minimum(lo, upper), np.minimum(hi, upper), np.minimum(m, upper)
    return m, lo, hi
