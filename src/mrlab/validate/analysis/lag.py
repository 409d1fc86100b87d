"""Delay between two signals by cross-correlation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal as sps

from mrlab.validate.analysis.timebase import _as_1d


@dataclass(frozen=True)
class Lag:
    """`lag_s` > 0 means y follows x (y(t) ~ x(t - lag_s)); `peak_corr` is the
    normalised correlation at the peak (1 = identical shapes)."""

    lag_s: float
    peak_corr: float


def xcorr_lag(x: np.ndarray, y: np.ndarray, rate_hz: float, *, max_lag_s: float) -> Lag:
    """Lag of y behind x from the peak of their cross-correlation within +-max_lag_s,
    refined to a fraction of a sample by a parabola through the peak. Each lag's sum is
    scaled by N / (N - |lag|) (unbiased estimate), so slow signals with broad peaks are
    not biased towards zero lag.

    Both signals must share one uniform time base (see `timebase.align`); means are
    removed first so offsets do not bias the peak.

    >>> t = np.arange(2000) / 100.0
    >>> x = np.sin(2 * np.pi * 0.3 * t) + np.sin(2 * np.pi * 0.71 * t)
    >>> y = np.sin(2 * np.pi * 0.3 * (t - 0.25)) + np.sin(2 * np.pi * 0.71 * (t - 0.25))
    >>> round(xcorr_lag(x, y, 100.0, max_lag_s=1.0).lag_s, 2)
    0.25
    """
    xv, yv = _as_1d("x", x), _as_1d("y", y)
    if xv.shape != yv.shape:
        raise ValueError(f"x and y differ in length: {xv.size} vs {yv.size}")
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    if not max_lag_s > 0:
        raise ValueError(f"max_lag_s must be > 0, got {max_lag_s}")
    if xv.size < 4:
        raise ValueError(f"xcorr_lag needs at least 4 samples, got {xv.size}")
    xv, yv = xv - xv.mean(), yv - yv.mean()
    den = float(np.sqrt((xv @ xv) * (yv @ yv)))
    if den == 0:
        return Lag(float("nan"), float("nan"))
    c = sps.correlate(yv, xv, mode="full", method="fft")
    lags = sps.correlation_lags(yv.size, xv.size, mode="full")
    m = int(min(round(max_lag_s * rate_hz), xv.size - 1))
    sel = (lags >= -m) & (lags <= m)
    c, lags = c[sel], lags[sel]
    c = c * (xv.size / (xv.size - np.abs(lags)))  # unbiased: a shrinking overlap must not pull the peak to 0
    k = int(np.argmax(c))
    frac = 0.0
    if 0 < k < c.size - 1:
        y0, y1, y2 = c[k - 1], c[k], c[k + 1]
        d = y0 - 2 * y1 + y2
        if d < 0:
            frac = 0.5 * (y0 - y2) / d
    return Lag(float((lags[k] + frac) / rate_hz), float(c[k] / den))
