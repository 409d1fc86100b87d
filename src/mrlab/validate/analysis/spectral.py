"""Empirical transfer functions (Welch cross-spectra), first-order-plus-delay fits and
-3 dB bandwidths: the frequency-response figures (A6, N2) from a chirp or any
broadband excitation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

from mrlab.validate.analysis.timebase import _as_1d


@dataclass(frozen=True)
class TransferEstimate:
    """H1 estimate y/x: H = Pxy / Pxx, with magnitude-squared coherence in [0, 1]."""

    freq_hz: NDArray[np.floating]
    h: NDArray[np.complex128]
    coherence: NDArray[np.float64]
    pxx: NDArray[np.float64]

    def band(self, f_lo_hz: float, f_hi_hz: float) -> NDArray[np.bool_]:
        """Mask of the frequency bins inside [f_lo_hz, f_hi_hz]."""
        return (self.freq_hz >= f_lo_hz) & (self.freq_hz <= f_hi_hz)


def transfer_function(
    x: np.ndarray,
    y: np.ndarray,
    rate_hz: float,
    *,
    segment_s: float,
    overlap: float = 0.5,
) -> TransferEstimate:
    """Transfer function from input x to output y by Welch averaging over Hann
    segments of `segment_s` (frequency resolution 1/segment_s) with `overlap`, each
    segment linearly detrended (the same estimates as scipy.signal.csd / welch).

    x and y must share one uniform time base at `rate_hz`.
    """
    xv, yv = _as_1d("x", x, finite=True), _as_1d("y", y, finite=True)
    if xv.shape != yv.shape:
        raise ValueError(f"x and y differ in length: {xv.size} vs {yv.size}")
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    if not 0 <= overlap < 1:
        raise ValueError(f"overlap must be in [0, 1), got {overlap}")
    nperseg = int(round(segment_s * rate_hz))
    if nperseg < 8:
        raise ValueError(f"segment_s={segment_s} gives {nperseg} samples per segment; need >= 8")
    if nperseg > xv.size:
        raise ValueError(f"segment_s={segment_s} s is longer than the signal ({xv.size / rate_hz:.3g} s)")
    step = max(1, nperseg - int(nperseg * overlap))
    n_seg = 1 + (xv.size - nperseg) // step
    f, pxx, pyy, pxy = _welch_spectra(xv, yv, rate_hz, nperseg, step, n_seg)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(pxx > 0, pxy / pxx, np.nan + 0j)
        coh = np.where((pxx > 0) & (pyy > 0), np.abs(pxy) ** 2 / (pxx * pyy), 0.0)
    return TransferEstimate(f, h, np.clip(coh.real, 0.0, 1.0), pxx)


def _welch_spectra(
    x: NDArray[np.float64], y: NDArray[np.float64], fs: float, nperseg: int, step: int, n_seg: int
) -> tuple[NDArray[np.floating], NDArray[np.float64], NDArray[np.float64], NDArray[np.complex128]]:
    """Welch auto and cross spectra (one-sided densities, scipy's conventions: Hann
    window, linear detrend per segment), computing each segment's FFT once for all three."""
    from scipy import (
        signal as sps,  # deferred: start-up time (issue 19), loads scipy only when used; lazy (start-up time)
    )
    win = sps.get_window("hann", nperseg)
    u = np.arange(nperseg) - (nperseg - 1) / 2.0
    uu = float(u @ u)
    spectra = []
    for v in (x, y):
        seg = sliding_window_view(v, nperseg)[::step][:n_seg]
        # least-squares line per segment, closed form (u is centred)
        seg = seg - seg.mean(axis=1, keepdims=True) - np.outer(seg @ u / uu, u)
        spectra.append(np.fft.rfft(seg * win, axis=1))
    fx, fy = spectra
    scale = 1.0 / (fs * float(win @ win))
    pxx = np.mean(np.abs(fx) ** 2, axis=0) * scale
    pyy = np.mean(np.abs(fy) ** 2, axis=0) * scale
    pxy = np.mean(np.conj(fx) * fy, axis=0) * scale
    one_sided = slice(1, None) if nperseg % 2 else slice(1, -1)
    for p_ in (pxx, pyy, pxy):
        p_[one_sided] *= 2
    return np.fft.rfftfreq(nperseg, 1.0 / fs), pxx, pyy, pxy


def fopdt_response(freq_hz: np.ndarray, gain: float, pole_hz: float, delay_s: float) -> NDArray[np.complex128]:
    """H(f) = gain * exp(-j 2 pi f delay) / (1 + j f / pole_hz): a single pole plus delay."""
    f = np.asarray(freq_hz, dtype=np.float64)
    h: NDArray[np.complex128] = gain * np.exp(-2j * np.pi * f * delay_s) / (1 + 1j * f / pole_hz)
    return h


@dataclass(frozen=True)
class FopdtFit:
    """First-order-plus-delay model of a transfer function. `pole_hz` is also its -3 dB
    bandwidth; `rms_error` is the weighted rms of |H_model - H| over the fitted bins."""

    gain: float
    pole_hz: float
    delay_s: float
    rms_error: float
    n_bins: int


def fit_fopdt(freq_hz: np.ndarray, h: np.ndarray, *, weights: np.ndarray | None = None) -> FopdtFit:
    """Least-squares fit of `fopdt_response` to complex H over the given bins.

    Starts from a grid over the pole (delay then from the phase residual by linear least
    squares) and refines all three parameters in log space, so gain, pole and delay stay
    positive. Weights are typically the coherence.
    """
    f = _as_1d("freq_hz", freq_hz)
    hv = np.asarray(h, dtype=np.complex128)
    if hv.shape != f.shape:
        raise ValueError(f"freq_hz and h differ in length: {f.size} vs {hv.size}")
    w = np.ones_like(f) if weights is None else _as_1d("weights", weights)
    if w.shape != f.shape:
        raise ValueError(f"weights and freq_hz differ in length: {w.size} vs {f.size}")
    ok = np.isfinite(hv) & (f > 0) & (w > 0)
    f, hv, w = f[ok], hv[ok], w[ok]
    if f.size < 4:
        raise ValueError(f"fit_fopdt needs at least 4 usable bins, got {f.size}")
    sw = np.sqrt(w)
    gain0 = float(np.abs(hv[np.argmin(f)]))
    phase = np.unwrap(np.angle(hv))
    best = None
    for pole in np.geomspace(f.min() / 4, f.max() * 20, 40):
        phase_resid = phase + np.arctan(f / pole)
        # phase = -2 pi f delay - atan(f / pole): delay by weighted least squares through 0
        delay = max(0.0, float(-np.sum(w * f * phase_resid) / (2 * np.pi * np.sum(w * f * f))))
        g = gain0 * np.sqrt(1 + (f.min() / pole) ** 2)
        cost = float(np.sum(w * np.abs(fopdt_response(f, g, pole, delay) - hv) ** 2))
        if best is None or cost < best[0]:
            best = (cost, g, pole, delay + 1e-6)
    assert best is not None

    def resid(p: NDArray[np.float64]) -> NDArray[np.float64]:
        d = sw * (fopdt_response(f, np.exp(p[0]), np.exp(p[1]), np.exp(p[2])) - hv)
        return np.concatenate([d.real, d.imag])

    lo = np.log([1e-6, 1e-4, 1e-7])  # gain, pole (Hz), delay (s): bounded so exp never overflows
    hi = np.log([1e6, 1e4, 10.0])
    p0 = np.clip(np.log([best[1], best[2], best[3]]), lo + 1e-9, hi - 1e-9)
    from scipy import optimize  # deferred: start-up time (issue 19), loads scipy only when used; lazy (start-up time)
    sol = optimize.least_squares(resid, p0, method="trf", bounds=(lo, hi), x_scale=1.0)
    g, pole, delay = np.exp(sol.x)
    err = fopdt_response(f, g, pole, delay) - hv
    rms = float(np.sqrt(np.sum(w * np.abs(err) ** 2) / np.sum(w)))
    return FopdtFit(float(g), float(pole), float(delay), rms, int(f.size))


def bandwidth_3db(freq_hz: np.ndarray, magnitude: np.ndarray, *, reference: float | None = None) -> float:
    """First frequency where `magnitude` falls below reference / sqrt(2), interpolated
    linearly in dB over log frequency; reference defaults to the lowest bin's magnitude.
    NaN when the magnitude never falls that far within the bins given.

    >>> f = np.linspace(0.1, 10, 500)
    >>> round(bandwidth_3db(f, np.abs(1 / (1 + 1j * f / 2.0)), reference=1.0), 3)
    2.0
    """
    f, m = _as_1d("freq_hz", freq_hz), _as_1d("magnitude", magnitude)
    if f.shape != m.shape:
        raise ValueError(f"freq_hz and magnitude differ in length: {f.size} vs {m.size}")
    ok = np.isfinite(m) & (m > 0) & (f > 0)
    f, m = f[ok], m[ok]
    if f.size < 2:
        raise ValueError("bandwidth_3db needs at least 2 positive bins")
    order = np.argsort(f)
    f, m = f[order], m[order]
    ref = float(m[0]) if reference is None else float(reference)
    if not ref > 0:
        raise ValueError(f"reference must be > 0, got {ref}")
    db = 20 * np.log10(m / ref)
    below = np.flatnonzero(db < -3.0103)
    if below.size == 0:
        return float("nan")
    k = int(below[0])
    if k == 0:
        return float(f[0])
    lf0, lf1 = np.log(f[k - 1]), np.log(f[k])
    d0, d1 = db[k - 1], db[k]
    frac = (-3.0103 - d0) / (d1 - d0)
    return float(np.exp(lf0 + frac * (lf1 - lf0)))
