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


class XYCloud:
    """A master-against-slave cloud fed block by block (bounded memory): the extent, the
    least-squares fit from running sums (shifted by the first block's means, so long runs
    keep their precision), an evenly spread sample of at most `max_points`, and the
    cursor samples decimated to `rate_hz`."""

    def __init__(self, max_points: int, rate_hz: float) -> None:
        self.max_points, self.rate_hz = max_points, rate_hz
        self.n = 0
        self.lo, self.hi = np.inf, -np.inf
        self._x0: float | None = None  # the first block's means (set with the first samples)
        self._y0: float | None = None
        self._sx = self._sy = self._sxx = self._sxy = self._syy = 0.0
        self._points: list[np.ndarray] = []
        self._cursor: list[np.ndarray] = []

    def add(self, t: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
        ok = np.isfinite(x) & np.isfinite(y)
        if not ok.all():  # (all finite, the usual case: no copies)
            t, x, y = t[ok], x[ok], y[ok]
        if x.size == 0:
            return
        if self._x0 is None:
            self._x0, self._y0 = float(x.mean()), float(y.mean())
        dx, dy = x - self._x0, y - self._y0
        self.n += x.size
        self._sx += float(dx.sum())
        self._sy += float(dy.sum())
        self._sxx += float((dx * dx).sum())
        self._sxy += float((dx * dy).sum())
        self._syy += float((dy * dy).sum())
        self.lo = min(self.lo, float(x.min()), float(y.min()))
        self.hi = max(self.hi, float(x.max()), float(y.max()))
        keep = spread_index(x.size, self.max_points)
        self._points.append(np.column_stack([x[keep], y[keep]]))
        if sum(len(p) for p in self._points) > 4 * self.max_points:
            self._points = [self.points()]
        di = decimate_index(t, self.rate_hz)
        self._cursor.append(np.column_stack([t[di], x[di], y[di]]))

    def points(self) -> np.ndarray:
        """(k, 2) x, y spread evenly over the samples seen, k <= max_points."""
        if not self._points:
            return np.zeros((0, 2))
        p = np.concatenate(self._points)
        return p[spread_index(len(p), self.max_points)]

    def cursor(self) -> np.ndarray:
        """(m, 3) t, x, y at about `rate_hz`."""
        return np.concatenate(self._cursor) if self._cursor else np.zeros((0, 3))

    def fit(self) -> LineFit | None:
        """The least-squares line over every sample added (as `line_fit` on them all)."""
        if self.n < 2 or self._x0 is None or self._y0 is None:  # (the means are set once n > 0)
            return None
        mx, my = self._sx / self.n, self._sy / self.n
        sxx = self._sxx - self.n * mx * mx
        sxy = self._sxy - self.n * mx * my
        syy = self._syy - self.n * my * my
        scale = self._sxx + self.n * (self._x0 or 0.0) ** 2
        if not sxx > 1e-24 * max(1.0, scale):
            return None
        slope = sxy / sxx
        intercept = (my + self._y0) - slope * (mx + self._x0)
        r2 = 1.0 - (syy - slope * sxy) / syy if syy > 0 else 1.0
        return LineFit(slope, intercept, r2, self.n)
