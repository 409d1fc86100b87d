"""Line fits and error statistics: how well one signal follows another."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrlab.validate.analysis.timebase import _as_1d


@dataclass(frozen=True)
class LineFit:
    """y ~ slope * x + intercept (least squares), Pearson r, and the rms deviation of y
    from the 1-1 line y = x (the paper's reference for motion transmission)."""

    slope: float
    intercept: float
    r: float
    rms_residual: float
    rms_from_identity: float
    n: int


def line_fit(x: np.ndarray, y: np.ndarray) -> LineFit:
    """Least-squares line of y on x with Pearson r.

    >>> f = line_fit(np.arange(5.0), 2 * np.arange(5.0) + 1)
    >>> round(f.slope, 9), round(f.intercept, 9), round(f.r, 9)
    (2.0, 1.0, 1.0)
    """
    xv, yv = _as_1d("x", x), _as_1d("y", y)
    if xv.shape != yv.shape:
        raise ValueError(f"x and y differ in length: {xv.size} vs {yv.size}")
    ok = np.isfinite(xv) & np.isfinite(yv)
    xv, yv = xv[ok], yv[ok]
    if xv.size < 3:
        raise ValueError(f"line_fit needs at least 3 finite points, got {xv.size}")
    xm, ym = xv.mean(), yv.mean()
    dx, dy = xv - xm, yv - ym
    sxx, syy, sxy = float(dx @ dx), float(dy @ dy), float(dx @ dy)
    if sxx == 0:
        raise ValueError("x is constant: no line can be fitted")
    slope = sxy / sxx
    r = sxy / np.sqrt(sxx * syy) if syy > 0 else 0.0
    res = dy - slope * dx
    return LineFit(
        slope=float(slope),
        intercept=float(ym - slope * xm),
        r=float(r),
        rms_residual=float(np.sqrt(np.mean(res**2))),
        rms_from_identity=float(np.sqrt(np.mean((yv - xv) ** 2))),
        n=int(xv.size),
    )


def pearson_r(x: np.ndarray, y: np.ndarray) -> float:
    """Pearson correlation of x and y (NaN when either is constant)."""
    xv, yv = _as_1d("x", x), _as_1d("y", y)
    if xv.shape != yv.shape:
        raise ValueError(f"x and y differ in length: {xv.size} vs {yv.size}")
    dx, dy = xv - xv.mean(), yv - yv.mean()
    den = np.sqrt(float(dx @ dx) * float(dy @ dy))
    return float(dx @ dy / den) if den > 0 else float("nan")


@dataclass(frozen=True)
class ErrorStats:
    """rms, max |e| and mean of an error signal (same unit as the error)."""

    rms: float
    max_abs: float
    mean: float
    n: int


def error_stats(err: np.ndarray) -> ErrorStats:
    """Statistics of an error column (NaNs ignored)."""
    e = _as_1d("err", err)
    e = e[np.isfinite(e)]
    if e.size == 0:
        raise ValueError("err has no finite sample")
    return ErrorStats(float(np.sqrt(np.mean(e**2))), float(np.max(np.abs(e))), float(np.mean(e)), int(e.size))
