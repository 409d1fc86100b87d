"""Noise-robust threshold crossing of a rising signal (e.g. line pressure reaching the
C2 fault level): filter, confirm with hysteresis, then refine the crossing time with a
local fit (a line, or a parabola where the window resolves the ramp's curvature) whose
standard error says how well the time is known.

The first raw sample above the level is no estimate on a slow ramp: 0.03 psi of noise on
a 0.4 psi/s ramp puts it ~0.2 s early. The fit uses only samples before `end_s` (the
fault: after it the pressure loop may pull the pressure down); its window grows while the
crossings of successive windows agree (a line through 0.1 s of an accelerating ramp put
the crossing after the fault). A reaction cannot precede what it reacts to: a fitted
crossing after `end_s` is clamped to it (latency 0). Accuracy: docs/accuracy-crossing.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

MIN_FIT_SAMPLES = 8
ICI_Z = 3.0  # windows grow while their crossings' +-ICI_Z se intervals still share a point
SLOPE_Z = 5.0  # a window's slope at the crossing must be this many se above 0 (else 1 / slope is noise)
CURVATURE_Z = 3.0  # a window's curvature counts when its coefficient is this many se from 0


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
    t_fit_s: float = math.nan  # the fit's own crossing, when it lay after the reaction (then t_s is the reaction)

    def value_at(self, t: float) -> float:
        """The level the fitted line reaches at `t` (a ramp's value without its noise)."""
        return float(self._level + self.slope_per_s * (t - self.t_s))

    _level: float = 0.0


def noise_sd(x: NDArray[np.float64]) -> float:
    """Robust noise sd of a smooth signal plus white noise: MAD of first differences / sqrt 2."""
    d = np.diff(x[np.isfinite(x)])
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(2)) if d.size else math.nan


def centered_mean(x: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Centered moving average over n samples (shorter at the ends); zero phase."""
    if n <= 1:
        return x.astype(np.float64, copy=True)
    c: NDArray[np.float64] = np.concatenate([[0.0], np.cumsum(x, dtype=np.float64)])
    i = np.arange(x.size)
    lo = np.clip(i - n // 2, 0, x.size)
    hi = np.clip(i - n // 2 + n, 0, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def _fit(
    t: NDArray[np.float64], x: NDArray[np.float64], deg: int
) -> tuple[NDArray[np.float64], NDArray[np.floating], float, float, float, int] | None:
    """Least-squares polynomial of degree `deg` in (t - t mean) / scale: (coefficients,
    their covariance, residual sd, t mean, scale, n), or None when too few samples."""
    n = t.size
    if n < MIN_FIT_SAMPLES or n <= deg + 1:
        return None
    tm = float(t.mean())
    scale = float(np.ptp(t)) / 2 or 1.0
    u = (t - tm) / scale
    a = np.vander(u, deg + 1, increasing=True)
    gram = a.T @ a
    try:
        inv = np.linalg.inv(gram)
    except np.linalg.LinAlgError:
        return None
    c = inv @ (a.T @ x)
    res = x - a @ c
    rsd = float(np.sqrt(res @ res / max(n - deg - 1, 1)))
    return c, inv * rsd**2, rsd, tm, scale, n


def _root(c: NDArray[np.float64], level: float, u_ref: float) -> float | None:
    """The rising root of poly(u) = level nearest u_ref (c increasing order, degree <= 2)."""
    if c.size == 2 or c[2] == 0.0:
        return (level - c[0]) / c[1] if c[1] > 0 else None
    roots = np.roots([c[2], c[1], c[0] - level])
    ok = [float(r.real) for r in roots if abs(r.imag) < 1e-12 and c[1] + 2 * c[2] * r.real > 0]
    return min(ok, key=lambda r: abs(r - u_ref)) if ok else None


def _window_crossing(
    t: NDArray[np.float64], x: NDArray[np.float64], level: float, u_ref_t: float, floor: float, max_ratio: float
) -> tuple[float, float, float, float, str] | None:
    """The crossing of one window's fit: a line, or a parabola when the window resolves
    its curvature (|c2| > CURVATURE_Z se; a line through a curving ramp misplaces the
    crossing by ~c w^2 / 6 / slope). (t, se, slope, residual ratio, model) or None."""
    line = _fit(t, x, 1)
    if line is None:
        return None
    best = line
    quad = _fit(t, x, 2)
    if quad is not None and abs(quad[0][2]) > CURVATURE_Z * math.sqrt(quad[1][2, 2]):
        best = quad
    c, cov, rsd, tm, scale, _ = best
    sd = max(noise_sd(x), floor)
    ratio = rsd / sd
    if ratio > max_ratio:
        return None
    u = _root(c, level, (u_ref_t - tm) / scale)
    if u is None:
        return None
    v = u ** np.arange(c.size)
    dv = np.arange(c.size) * np.concatenate([[0.0], u ** np.arange(c.size - 1)])
    slope = float(dv @ c) / scale
    if slope * scale < SLOPE_Z * math.sqrt(max(float(dv @ cov @ dv), 0.0)):
        return None  # the rise is not resolved in this window: its crossing has no meaningful se
    se = math.sqrt(max(float(v @ cov @ v), 0.0)) / slope
    return tm + u * scale, se, slope, ratio, "parabola" if c.size == 3 else "line"


def _line_crossing(
    t: NDArray[np.float64], x: NDArray[np.float64], level: float, lo: float, hi: float, t_ref: float, floor: float,
    max_ratio: float, min_half: float,
) -> tuple[float, float, float, tuple[float, float], float, str] | None:
    """Fit x over windows about `t_ref` within [lo, hi], doubling from `min_half` (a line, or
    a parabola on a curving ramp; a window whose residual is not noise-like against its own
    noise sd, at least `floor`, is skipped), and keep the longest whose crossing's interval
    still overlaps every shorter one's (intersection of confidence intervals: a longer
    window is more precise until the curve's misfit moves its crossing); (crossing time,
    its se, slope, window, residual ratio, model)."""
    top = max(t_ref - lo, hi - t_ref)
    best, lo_ci, hi_ci = None, -math.inf, math.inf
    half = min_half
    while True:
        a, b = max(lo, t_ref - half), min(hi, t_ref + half)
        if b - a < min_half:
            a = b - min_half
        sel = (t >= a) & (t <= b)
        hit = _window_crossing(t[sel], x[sel], level, t_ref, floor, max_ratio)
        if hit is not None:
            tc, se, slope, ratio, model = hit
            lo_ci, hi_ci = max(lo_ci, tc - ICI_Z * se), min(hi_ci, tc + ICI_Z * se)
            if lo_ci > hi_ci:
                break
            best = tc, se, slope, (float(a), float(b)), ratio, model
        if half >= top:
            break
        half = min(2 * half, top)
    return best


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
            tc, se, slope, win, ratio, model = hit
            return _causal(Crossing(tc, se, f"{model} fit", t_rough, slope, sd, h, win, ratio, _level=level), end_s)
        se = (sd / math.sqrt(n)) / slope_f if slope_f > 0 else math.inf
        return Crossing(t_rough, se, "interpolated", t_rough, slope_f, sd, h, (float(t[j]), float(t[j + 1])),
                        math.nan, _level=level)
    if not math.isfinite(end_s):
        return None
    # reacted before the filtered signal cleared level + h: extrapolate the ramp that led there
    # a detector on raw samples fires up to ~3 sd early; 1e-4 of the level: sensor resolution
    near = max(float(hysteresis), 3.0 * sd, 1e-4 * abs(level))
    hit = _line_crossing(t, x, level, max(t[start], t[-1] - fit_s), float(t[-1]), float(t[-1]), floor,
                         max_residual_ratio, min_half)
    if hit is not None:
        tc, se, slope, win, ratio, model = hit
        if slope * (end_s - tc) >= -near:  # the fitted ramp at the reaction was (near) the level
            return _causal(Crossing(tc, se, f"{model} fit, extrapolated to the reaction", float(tc), slope, sd, h, win,
                                    ratio, _level=level), end_s)
    # a rise too fast or too curved for a line: the last raw up-crossing before the reaction
    up = np.flatnonzero((x[start:-1] < level) & (x[start + 1:] >= level))
    if up.size == 0 or x[-1] < level - near or x[-1] < level - 3.0 * sd:
        return None
    j = start + int(up[-1])
    frac = (level - x[j]) / (x[j + 1] - x[j])
    tc = float(t[j] + frac * (t[j + 1] - t[j]))
    slope = float((x[j + 1] - x[j]) / (t[j + 1] - t[j]))
    return Crossing(tc, sd / slope, "interpolated on raw samples before the reaction", tc, slope, sd, h,
                    (float(t[j]), float(t[j + 1])), math.nan, _level=level)


def _causal(c: Crossing, end_s: float) -> Crossing:
    """A detector reacts at or after the crossing it detects: a fitted crossing after the
    reaction (the fit's error, or a detector that fired within the noise of the level) is
    the reaction itself, latency 0; the fit's own time is kept in `t_fit_s`."""
    if not c.t_s > end_s:
        return c
    return replace(c, t_s=float(end_s), t_fit_s=c.t_s, method=c.method + ", after the reaction: clamped to it")
