"""Decimation of a signal for plots (pure numpy): min/max per bucket, which keeps every
peak, and LTTB (largest triangle three buckets, Steinarsson 2013), which keeps the
shape. Both keep the first and last sample and never return more than `max_points`.
"""

from __future__ import annotations

import numpy as np


def _check(t, y, max_points: int, least: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t)
    y = np.asarray(y, dtype=np.float64)
    if t.ndim != 1 or y.ndim != 1 or t.shape != y.shape:
        raise ValueError(f"t and y must be 1-D arrays of one length, got shapes {t.shape} and {y.shape}")
    if isinstance(max_points, bool) or not isinstance(max_points, (int, np.integer)) or max_points < least:
        raise ValueError(f"max_points must be an integer >= {least}, got {max_points!r}")
    if np.isnan(y).any():
        raise ValueError(f"y has NaN at index {int(np.flatnonzero(np.isnan(y))[0])}: decimation needs finite values")
    if t.size > 1 and np.any(t[1:] < t[:-1]):
        raise ValueError(f"t must be non-decreasing (first decrease at index {int(np.flatnonzero(t[1:] < t[:-1])[0]) + 1})")
    return t, y


def minmax_indices(t, y, max_points: int) -> np.ndarray:
    """Sorted indices: the first and last sample plus the min and max of each of
    (max_points - 2) // 2 equal-count buckets in between. The global extremes are kept."""
    t, y = _check(t, y, max_points, 4)
    n = y.size
    if n <= max_points:
        return np.arange(n)
    inner = y[1:-1]
    m = -(-inner.size // ((max_points - 2) // 2))  # samples per bucket
    buckets = -(-inner.size // m)
    pad = buckets * m - inner.size
    lo = np.concatenate([inner, np.full(pad, np.inf)]).reshape(buckets, m).argmin(axis=1)
    hi = np.concatenate([inner, np.full(pad, -np.inf)]).reshape(buckets, m).argmax(axis=1)
    base = 1 + np.arange(buckets) * m
    return np.unique(np.concatenate(([0], base + lo, base + hi, [n - 1])))


def minmax(t, y, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) decimated by min/max per bucket; see `minmax_indices`."""
    idx = minmax_indices(t, y, max_points)
    return np.asarray(t)[idx], np.asarray(y, dtype=np.float64)[idx]


def lttb_indices(t, y, max_points: int) -> np.ndarray:
    """Sorted indices chosen by LTTB: first, last, and in each of max_points - 2 buckets
    the sample making the largest triangle with the previous pick and the next bucket's
    mean. Bucket means and ranges are vectorised; the pick is sequential by definition."""
    t, y = _check(t, y, max_points, 3)
    n = y.size
    if n <= max_points:
        return np.arange(n)
    x = (t - t[0]).astype(np.float64)  # relative: ns since the first sample stay exact
    k = max_points - 2
    every = (n - 2) / k
    edges = (np.floor(np.arange(k + 1) * every) + 1).astype(np.int64)
    edges[-1] = n - 1
    cx, cy = np.concatenate(([0.0], np.cumsum(x))), np.concatenate(([0.0], np.cumsum(y)))
    nxt_lo = np.append(edges[1:-1], n - 1)
    nxt_hi = np.append(edges[2:], n)
    cnt = nxt_hi - nxt_lo
    mean_x = (cx[nxt_hi] - cx[nxt_lo]) / cnt
    mean_y = (cy[nxt_hi] - cy[nxt_lo]) / cnt
    out = np.empty(k + 2, dtype=np.int64)
    out[0], out[-1] = 0, n - 1
    a = 0
    for i in range(k):
        s, e = edges[i], edges[i + 1]
        bx, by = x[s:e], y[s:e]
        area = np.abs((x[a] - mean_x[i]) * (by - y[a]) - (x[a] - bx) * (mean_y[i] - y[a]))
        a = s + int(np.argmax(area))
        out[i + 1] = a
    return out


def lttb(t, y, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) decimated by LTTB; see `lttb_indices`."""
    idx = lttb_indices(t, y, max_points)
    return np.asarray(t)[idx], np.asarray(y, dtype=np.float64)[idx]
