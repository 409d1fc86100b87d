"""Delay between two signals by cross-correlation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrlab.validate.analysis.timebase import _as_1d


@dataclass(frozen=True)
class Lag:
    """`lag_s` > 0 means y follows x (y(t) ~ x(t - lag_s)); `peak_corr` is the
    normalised correlation at the peak (1 = identical shapes)."""

    lag_s: float
    peak_corr: float


def xcorr_lag(x: np.ndarray, y: np.ndarray, rate_hz: float, *, max_lag_s: float) -> Lag:
    """Lag of y behind x from the peak of their cross-correlation within +-max_lag_s,
    refined to a fraction of a sample by a parabola through the peak. The score at each lag
    is the Pearson r over the overlapping samples only (sums from one FFT correlation and
    cumulative sums), so slow signals with broad peaks are not biased towards zero lag.

    Both signals must share one uniform time base (see `timebase.align`); means are
    removed first so offsets do not bias the peak.

    >>> t = np.arange(2000) / 100.0
    >>> x = np.sin(2 * np.pi * 0.3 * t) + np.sin(2 * np.pi * 0.71 * t)
    >>> y = np.sin(2 * np.pi * 0.3 * (t - 0.25)) + np.sin(2 * np.pi * 0.71 * (t - 0.25))
    >>> round(xcorr_lag(x, y, 100.0, max_lag_s=1.0).lag_s, 2)
    0.25
    """
    xv, yv = _as_1d("x", x, finite=True), _as_1d("y", y, finite=True)
    if xv.shape != yv.shape:
        raise ValueError(f"x and y differ in length: {xv.size} vs {yv.size}")
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    if not max_lag_s > 0:
        raise ValueError(f"max_lag_s must be > 0, got {max_lag_s}")
    if xv.size < 4:
        raise ValueError(f"xcorr_lag needs at least 4 samples, got {xv.size}")
    n = xv.size
    xv, yv = xv - xv.mean(), yv - yv.mean()
    if not (np.any(xv) and np.any(yv)):
        return Lag(float("nan"), float("nan"))
    m = int(min(round(max_lag_s * rate_hz), n - 2))
    lags = np.arange(-m, m + 1)
    from scipy import (
        signal as sps,  # deferred: start-up time (issue 19), loads scipy only when used; lazy: scipy.signal alone is ~2 s of a cold start
    )
    full = sps.correlate(yv, xv, mode="full", method="fft")  # full[j]: sum_n y[n + k] x[n], k = j - (n - 1)
    sxy = full[lags + n - 1]
    cx, cy = np.r_[0.0, np.cumsum(xv)], np.r_[0.0, np.cumsum(yv)]
    cxx, cyy = np.r_[0.0, np.cumsum(xv * xv)], np.r_[0.0, np.cumsum(yv * yv)]
    pos = lags >= 0
    # overlap of x and y shifted by k: x[a:b], y[a + k:b + k]
    xa = np.where(pos, 0, -lags)
    xb = np.where(pos, n - lags, n)
    ya, yb = xa + lags, xb + lags
    cnt = (xb - xa).astype(np.float64)
    sx, sy = cx[xb] - cx[xa], cy[yb] - cy[ya]
    vx = cxx[xb] - cxx[xa] - sx * sx / cnt
    vy = cyy[yb] - cyy[ya] - sy * sy / cnt
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (sxy - sx * sy / cnt) / np.sqrt(vx * vy)
    c = np.where(np.isfinite(c), c, -np.inf)
    k = int(np.argmax(c))
    frac = 0.0
    if 0 < k < c.size - 1 and np.isfinite(c[k - 1]) and np.isfinite(c[k + 1]):
        y0, y1, y2 = c[k - 1], c[k], c[k + 1]
        d = y0 - 2 * y1 + y2
        if d < 0:
            frac = 0.5 * (y0 - y2) / d
    return Lag(float((lags[k] + frac) / rate_hz), float(c[k]))
