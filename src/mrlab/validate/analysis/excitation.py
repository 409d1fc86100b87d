"""What an input signal excites: its frequency band (from its own spectrum), how long it
holds still, and its noise floor. The validity gates of the frequency-response and
tracking checks: a sweep must move, sweep a band, and not be a staircase of holds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrlab.validate.analysis.timebase import _as_1d


@dataclass(frozen=True)
class Excitation:
    """`f_lo_hz`..`f_hi_hz` hold the central `fraction` of the input's energy (mean and
    linear trend removed, DC excluded); `still_fraction` is the share of the record in
    which the input stays within `still_rel` of its range over `still_window_s`;
    `noise_sigma` is a white-noise sigma estimate, `range` the input's peak-to-peak."""

    f_lo_hz: float
    f_hi_hz: float
    fraction: float
    still_fraction: float
    noise_sigma: float
    range: float

    @property
    def octaves(self) -> float:
        return float(np.log2(self.f_hi_hz / self.f_lo_hz)) if self.f_lo_hz > 0 else float("inf")


def noise_sigma(x: np.ndarray) -> float:
    """White-noise sigma from the median |4th difference| (blind to smooth motion):
    the 4th difference of white noise has std sqrt(70) sigma, its median |.| 0.6745 of that."""
    v = _as_1d("x", x)
    if v.size < 6:
        return float("nan")
    return float(np.median(np.abs(np.diff(v, 4))) / (0.6745 * np.sqrt(70)))


def excitation(x: np.ndarray, rate_hz: float, *, fraction: float = 0.95, still_window_s: float = 0.5,
               still_rel: float = 0.05) -> Excitation:
    """Band, holds and noise of input x sampled uniformly at rate_hz.

    >>> t = np.arange(0, 60, 0.01)
    >>> e = excitation(np.sin(2 * np.pi * (0.1 * t + 0.9 * t**2 / 120)), 100.0)
    >>> 0.1 <= e.f_lo_hz < 0.2 and 0.9 < e.f_hi_hz <= 1.05, e.still_fraction < 0.1
    (True, True)
    """
    v = _as_1d("x", x, finite=True)
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    if not 0 < fraction < 1:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    if v.size < 16:
        raise ValueError(f"excitation needs at least 16 samples, got {v.size}")
    n = v.size
    u = np.arange(n) - (n - 1) / 2
    d = v - v.mean() - u * (u @ v) / (u @ u)
    from scipy import (
        fft as sp_fft,  # deferred: start-up time (issue 19), loads scipy only when used; lazy (start-up time)
    )
    nf = sp_fft.next_fast_len(n, real=True)  # zero-padded to a fast length: same energy split
    p = np.abs(sp_fft.rfft(d, nf)) ** 2
    f = np.fft.rfftfreq(nf, 1 / rate_hz)
    p[0] = 0.0
    tot = p.sum()
    rng = float(np.ptp(v))
    sig = noise_sigma(v)
    if not tot > 0:
        return Excitation(float("nan"), float("nan"), fraction, 1.0, sig, rng)
    c = np.cumsum(p) / tot
    tail = (1 - fraction) / 2
    lo = float(f[np.searchsorted(c, tail)])
    hi = float(f[min(int(np.searchsorted(c, 1 - tail)), f.size - 1)])
    w = max(2, int(round(still_window_s * rate_hz)))
    from scipy import ndimage  # deferred: start-up time (issue 19), loads scipy only when used; lazy (start-up time)

    span = ndimage.maximum_filter1d(v, w) - ndimage.minimum_filter1d(v, w)
    still = float(np.mean(span <= still_rel * rng)) if rng > 0 else 1.0
    return Excitation(max(lo, f[1]), hi, fraction, still, sig, rng)


def active_span(x: np.ndarray, rate_hz: float, *, window_s: float = 1.0, rel: float = 0.1,
                before_s: float = 1.0, after_s: float = 3.0) -> tuple[int, int]:
    """[i0, i1) from the first to the last sample where x moves (its range over
    `window_s` exceeds `rel` of the largest such range), widened by `before_s` and
    `after_s` (the output's delay and settling) within the record. The whole record
    when x never moves."""
    v = _as_1d("x", x, finite=True)
    w = max(2, int(round(window_s * rate_hz)))
    from scipy import ndimage  # deferred: start-up time (issue 19), loads scipy only when used; lazy (start-up time)

    span = ndimage.maximum_filter1d(v, w) - ndimage.minimum_filter1d(v, w)
    top = float(span.max()) if span.size else 0.0
    if not top > 0:
        return 0, v.size
    on = np.flatnonzero(span > rel * top)
    i0 = max(0, int(on[0]) - int(before_s * rate_hz))
    i1 = min(v.size, int(on[-1]) + 1 + int(after_s * rate_hz))
    return i0, i1
