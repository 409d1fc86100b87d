"""Noise-robust threshold crossing of a rising signal (e.g. line pressure reaching the
C2 fault level): filter, confirm with hysteresis, then refine the crossing time with a
local straight-line fit whose standard error says how well the time is known.

The first raw sample above the level is no estimate on a slow ramp: 0.03 psi of noise on
a 0.4 psi/s ramp puts it ~0.2 s early. The fit uses only samples before `end_s` (the
fault: after it the pressure loop may pull the pressure down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_FIT_SAMPLES = 8


@dataclass(frozen=True)
class Crossing:
    """Where x(t) first rises through `level`: `t_s` (fit, or interpolation on the
    filtered signal when no fit is valid) with its standard error `se_s`."""

    t_s: float
    se_s: float
    method: str  # "line fit" | "interpolated"
    t_rough_s: float  # interpolated on the filtered signal
    slope_per_s: float  # of the fit (or of the filtered signal at the crossing)
    noise_sd: float  # robust sd of the raw samples' noise
    hysteresis: float  # the band used to confirm the crossing
    fit_window_s: tuple[float, float]
    fit_residual_ratio: float  # fit residual sd / noise sd (~1 on a straight ramp)

    def value_at(self, t: float) -> float:
        """The level the fitted line reaches at `t` (a ramp's value without its noise)."""
        return float(self._level + self.slope_per_s * (t - self.t_s))

    _level: float = 0.0


def noise_sd(x: np.ndarray) -> float:
    """Robust noise sd of a smooth signal plus white noise: MAD of first differences / sqrt 2."""
    d = np.diff(x[np.isfinite(x)])
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(2)) if d.size else math.nan


def centered_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Centered moving average over n samples (shorter at the ends); zero phase."""
    if n <= 1:
        return x.astype(np.float64, copy=True)
    c = np.concatenate([[0.0], np.cumsum(x, dtype=np.float64)])
    i = np.arange(x.size)
    lo = np.clip(i - n // 2, 0, x.size)
    hi = np.clip(i - n // 2 + n, 0, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def _fit(t: np.ndarray, x: np.ndarray) -> tuple[float, float, float, float, float, int] | None:
    """(t mean, x mean, slope, residual sd, Sxx, n) of a least-squares line."""
    n = t.size
    if n < MIN_FIT_SAMPLES:
        return None
    tm, xm = float(t.mean()), float(x.mean())
    dt = t - tm
    sxx = float(dt @ dt)
    if sxx <= 0:
        return None
    b = float(dt @ (x - xm)) / sxx
    res = x - xm - b * dt
    return tm, xm, b, float(np.sqrt(res @ res / max(n - 2, 1))), sxx, n


def _line_crossing(t, x, level, lo, hi, t_ref, floor, max_ratio, min_half):
    """Fit a line to x over [lo, hi] around `t_ref`, halving the window about t_ref until
    its residual is noise-like (against the window's own noise sd, at least `floor`);
    (crossing time, its se, slope, window, residual ratio)."""
    half = max(t_ref - lo, hi - t_ref)
    while half >= min_half:
        a, b = max(lo, t_ref - half), min(hi, t_ref + half)
        if b - a < min_half:
            a = b - min_half
        sel = (t >= a) & (t <= b)
        fit = _fit(t[sel], x[sel])
        if fit is not None:
            tm, xm, slope, rsd, sxx, m = fit
            sd = max(noise_sd(x[sel]), floor)
            ratio = rsd / sd
            if slope > 0 and ratio <= max_ratio:
                tc = tm + (level - xm) / slope
                se = rsd / slope * math.sqrt(1.0 / m + (tc - tm) ** 2 / sxx)
                return tc, se, slope, (float(a), float(b)), ratio
        half /= 2
    return None


def first_crossing(
    t_s: np.ndarray,
    x: np.ndarray,
    level: float,
    *,
    smooth_s: float = 0.05,
    hysteresis: float = 0.0,
    fit_s: float = 5.0,
    end_s: float = math.inf,
    max_residual_ratio: float = 1.5,
) -> Crossing | None:
    """The first rise of `x` through `level` using samples up to `end_s` only (the first
    reaction to it, e.g. the fault; after it the signal may be pulled down).

    Confirmed when the filtered signal (centered mean over `smooth_s`) goes from below
    `level - h` to above `level + h`, h = max(hysteresis, 3 x the filtered noise sd); the
    time is then a straight-line fit over at most `fit_s` either side (shrunk until its
    residual is within `max_residual_ratio` of the noise), else interpolated on the filtered
    signal. When the reaction came before confirmation, the fit over the last `fit_s` before
    it is extrapolated, provided the fitted line had come within 3 raw noise sd of the level
(a detector on raw samples fires that early); None
    when the signal never rose through the level (or was above it from the start)."""
    t = np.asarray(t_s, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(x) & (t < end_s)
    t, x = t[ok], x[ok]
    if t.size < 3:
        return None
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        raise ValueError("time stamps are not increasing")
    n = max(1, int(round(smooth_s / dt)))
    f = centered_mean(x, n)
    floor = 1e-9 * max(abs(level), float(np.max(np.abs(x))))  # a noise-free log: rounding only
    sd = max(noise_sd(x), floor)
    h = max(float(hysteresis), 3.0 * sd / math.sqrt(n)) if math.isfinite(sd) else float(hysteresis)
    below = f < level - h
    if not below.any():
        return None
    start = int(np.argmax(below))
    above = np.flatnonzero(f[start:] >= level + h)
    min_half = MIN_FIT_SAMPLES * dt
    if above.size:
        k = start + int(above[0])
        under = np.flatnonzero(f[start:k] < level)  # the crossing lies between j and j + 1
        j = start + int(under[-1])
        a, b = f[j], f[j + 1]
        frac = (level - a) / (b - a) if b != a else 0.0
        t_rough = float(t[j] + frac * (t[j + 1] - t[j]))
        slope_f = float((b - a) / (t[j + 1] - t[j]))
        hit = _line_crossing(t, x, level, t_rough - fit_s, min(t_rough + fit_s, t[-1]), t_rough, floor,
                             max_residual_ratio, min_half)
        if hit is not None and abs(hit[0] - t_rough) <= max(fit_s / 2, 10 * dt):
            tc, se, slope, win, ratio = hit
            return Crossing(tc, se, "line fit", t_rough, slope, sd, h, win, ratio, level)
        se = (sd / math.sqrt(n)) / slope_f if slope_f > 0 else math.inf
        return Crossing(t_rough, se, "interpolated", t_rough, slope_f, sd, h, (float(t[j]), float(t[j + 1])),
                        math.nan, level)
    if not math.isfinite(end_s):
        return None
    # reacted before the filtered signal cleared level + h: extrapolate the ramp that led there
    # a detector on raw samples fires up to ~3 sd early; 1e-4 of the level: sensor resolution
    near = max(float(hysteresis), 3.0 * sd, 1e-4 * abs(level))
    hit = _line_crossing(t, x, level, max(t[start], t[-1] - fit_s), float(t[-1]), float(t[-1]), floor,
                         max_residual_ratio, min_half)
    if hit is not None:
        tc, se, slope, win, ratio = hit
        if slope * (end_s - tc) >= -near:  # the fitted ramp at the reaction was (near) the level
            return Crossing(tc, se, "line fit, extrapolated to the reaction", float(tc), slope, sd, h, win, ratio, level)
    # a rise too fast or too curved for a line: the last raw up-crossing before the reaction
    up = np.flatnonzero((x[start:-1] < level) & (x[start + 1:] >= level))
    if up.size == 0 or x[-1] < level - near or x[-1] < level - 3.0 * sd:
        return None
    j = start + int(up[-1])
    frac = (level - x[j]) / (x[j + 1] - x[j])
    tc = float(t[j] + frac * (t[j + 1] - t[j]))
    slope = float((x[j + 1] - x[j]) / (t[j + 1] - t[j]))
    return Crossing(tc, sd / slope, "interpolated on raw samples before the reaction", tc, slope, sd, h,
                    (float(t[j]), float(t[j + 1])), math.nan, level)
