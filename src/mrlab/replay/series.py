"""Pure numpy preparation of replay series: decimation, transmission references and
errors, line fits, change points. No rr.* here: the exporter turns these into columns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def decimate_index(t_s: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices of the first sample in each 1/rate_hz bin of `t_s` (sorted seconds), so a
    1 kHz run gives ~rate_hz rows per second; every sample when the input is slower."""
    if not (rate_hz > 0 and np.isfinite(rate_hz)):
        raise ValueError(f"rate_hz must be finite and > 0, got {rate_hz}")
    t = np.asarray(t_s, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"t_s must be 1-D, got shape {t.shape}")
    if t.size == 0:
        return np.zeros(0, dtype=np.int64)
    if np.any(np.diff(t) < 0):
        raise ValueError("t_s must be sorted (non-decreasing)")
    b = np.floor((t - t[0]) * rate_hz).astype(np.int64)
    keep = np.ones(t.size, dtype=bool)
    keep[1:] = b[1:] != b[:-1]
    return np.flatnonzero(keep)


def spread_index(n: int, max_points: int) -> np.ndarray:
    """At most `max_points` indices spread evenly over range(n), first and last included."""
    if max_points < 2:
        raise ValueError(f"max_points must be >= 2, got {max_points}")
    if n <= max_points:
        return np.arange(n, dtype=np.int64)
    return np.unique(np.linspace(0, n - 1, max_points).round().astype(np.int64))


def resample(t_from: np.ndarray, values: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    """`values` sampled at `t_from`, linearly interpolated at `t_to`; NaN outside the
    span of `t_from` (no extrapolation: an error there would be invented)."""
    tf = np.asarray(t_from, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    tt = np.asarray(t_to, dtype=np.float64)
    if tf.shape != v.shape or tf.ndim != 1:
        raise ValueError(f"t_from and values must be 1-D of one length, got {tf.shape} and {v.shape}")
    if tf.size == 0:
        return np.full(tt.shape, np.nan)
    if tf.size == tt.size and np.array_equal(tf, tt):
        return v.copy()
    out = np.interp(tt, tf, v)
    out[(tt < tf[0]) | (tt > tf[-1])] = np.nan
    return out


@dataclass(frozen=True)
class LineFit:
    """y = slope * x + intercept by least squares, with the r^2 of the fit."""

    slope: float
    intercept: float
    r2: float
    n: int

    def label(self, unit: str) -> str:
        sign = "+" if self.intercept >= 0 else "-"
        return f"fit y = {self.slope:.3f} x {sign} {abs(self.intercept):.3g} {unit} (r2 {self.r2:.3f}, n {self.n})"


def line_fit(x: np.ndarray, y: np.ndarray) -> LineFit | None:
    """Least-squares line through the finite (x, y) pairs; None when fewer than two pairs
    or x does not vary (a fit would be undetermined, not zero)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have one shape, got {x.shape} and {y.shape}")
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.all():
        x, y = x[ok], y[ok]
    if x.size < 2:
        return None
    # sums of products, not np.dot: BLAS ddot threads stall on a busy machine (measured
    # 15 ms vs 1 ms for 600 k samples), and numpy's pairwise sum is as accurate
    xm, ym = x.mean(), y.mean()
    dx, dy = x - xm, y - ym
    sxx = float((dx * dx).sum())
    if not sxx > 1e-24 * max(1.0, float((x * x).sum())):
        return None
    slope = float((dx * dy).sum()) / sxx
    intercept = float(ym - slope * xm)
    res = dy - slope * dx
    syy = float((dy * dy).sum())
    r2 = 1.0 - float((res * res).sum()) / syy if syy > 0 else 1.0
    return LineFit(slope, intercept, r2, int(x.size))


def change_index(values: np.ndarray) -> np.ndarray:
    """Indices where a discrete signal takes a new value (the first sample included)."""
    v = np.asarray(values)
    if v.ndim != 1:
        raise ValueError(f"values must be 1-D, got shape {v.shape}")
    if v.size == 0:
        return np.zeros(0, dtype=np.int64)
    keep = np.ones(v.size, dtype=bool)
    keep[1:] = v[1:] != v[:-1]
    return np.flatnonzero(keep)


def nice_ticks(lo: float, hi: float, target: int = 5) -> np.ndarray:
    """Round tick values (1, 2, 5 x 10^k steps) covering [lo, hi], about `target` of them."""
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError(f"lo and hi must be finite, got {lo}, {hi}")
    if hi < lo:
        lo, hi = hi, lo
    span = hi - lo
    if span == 0:
        span = abs(lo) or 1.0
        lo, hi = lo - span / 2, hi + span / 2
    raw = (hi - lo) / max(target, 1)
    mag = 10.0 ** np.floor(np.log10(raw))
    step = mag * min((m for m in (1.0, 2.0, 5.0, 10.0) if m * mag >= raw), default=10.0)
    first = np.ceil(lo / step - 1e-9) * step
    ticks = np.arange(first, hi + step * 1e-9, step)
    return np.round(ticks / step) * step
