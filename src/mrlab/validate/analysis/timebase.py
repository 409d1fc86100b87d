"""Time bases: sample-clock statistics and putting two signals on one time grid.

Every analysis that compares two signals (slave vs master, IMU vs FK) first aligns them
here, so that different topic clocks never silently mismatch sample for sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _as_1d(name: str, a: np.ndarray, *, finite: bool = False) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has {np.count_nonzero(~np.isfinite(arr))} non-finite samples")
    return arr


@dataclass(frozen=True)
class ClockStats:
    """Sample-clock figures of one stream (times in s)."""

    n: int
    rate_hz: float  # 1 / median interval
    dt_median_s: float
    jitter: float  # std of the ordinary intervals (0 < dt <= gap_factor x median) / median
    max_gap_s: float  # longest interval
    n_gaps: int  # intervals longer than gap_factor x median
    n_nonmonotonic: int  # intervals <= 0 (repeated or backwards timestamps)
    start_s: float
    end_s: float
    jitter_mad: float = float("nan")  # 1.4826 MAD of the ordinary intervals / median (robust sigma)
    jitter_p99: float = float("nan")  # 99th percentile of |dt - median| / median, ordinary intervals
    n_ordinary: int = 0  # intervals the jitter is measured on


def clock_stats(t_s: np.ndarray, *, gap_factor: float = 3.0) -> ClockStats:
    """Rate, jitter, gaps and monotonicity of a timestamp column.

    Gaps (intervals > gap_factor x median) belong to `max_gap_s`/`n_gaps`; jitter is the
    spread of the other, ordinary intervals, so one hole in a perfect clock is no jitter.

    >>> clock_stats(np.arange(5) * 0.01).rate_hz
    100.0
    """
    t = _as_1d("t_s", t_s)
    if t.size < 3:
        raise ValueError(f"t_s needs at least 3 samples, got {t.size}")
    return clock_from_intervals(np.diff(t), float(t[0]), float(t[-1]), gap_factor=gap_factor)


def clock_from_intervals(dt: np.ndarray, start_s: float, end_s: float, *, gap_factor: float = 3.0) -> ClockStats:
    """`clock_stats` from the intervals `np.diff(t)` and the first and last time: the
    streaming form (`validate.stream` joins the intervals of a run's blocks), same figures."""
    if dt.size < 2:
        raise ValueError(f"t_s needs at least 3 samples, got {dt.size + 1}")
    if gap_factor <= 1:
        raise ValueError(f"gap_factor must be > 1, got {gap_factor}")
    pos = dt[dt > 0]
    if pos.size == 0:
        raise ValueError("t_s has no increasing interval")
    med = float(np.median(pos))
    ordinary = pos[pos <= gap_factor * med]  # never empty: the median interval is in it
    mad, p99 = np.percentile(np.abs(ordinary - med), [50, 99])  # one partition for both
    return ClockStats(
        n=int(dt.size + 1),
        rate_hz=round(1.0 / med, 9),
        dt_median_s=med,
        jitter=float(np.std(ordinary) / med),
        max_gap_s=float(dt.max()),
        n_gaps=int(np.count_nonzero(dt > gap_factor * med)),
        n_nonmonotonic=int(np.count_nonzero(dt <= 0)),
        start_s=start_s,
        end_s=end_s,
        jitter_mad=float(1.4826 * mad / med),
        jitter_p99=float(p99 / med),
        n_ordinary=int(ordinary.size),
    )


def uniform_rate_hz(t_s: np.ndarray) -> float:
    """Sample rate of a (near-)uniform time base, from the median interval."""
    t = _as_1d("t_s", t_s)
    if t.size < 2:
        raise ValueError(f"t_s needs at least 2 samples, got {t.size}")
    dt = np.diff(t)
    med = float(np.median(dt))
    if not med > 0:
        raise ValueError("t_s is not increasing")
    return 1.0 / med


def align(
    t_a: np.ndarray,
    a: np.ndarray,
    t_b: np.ndarray,
    b: np.ndarray,
    *,
    rate_hz: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signals a and b on one uniform grid over their common span: (t_s, a, b).

    Same time bases are returned as they are (no copy); otherwise both are linearly
    interpolated onto a grid at `rate_hz` (default: the faster stream's rate).
    """
    ta, xa = _as_1d("t_a", t_a), _as_1d("a", a)
    tb, xb = _as_1d("t_b", t_b), _as_1d("b", b)
    if ta.shape != xa.shape:
        raise ValueError(f"t_a and a differ in length: {ta.size} vs {xa.size}")
    if tb.shape != xb.shape:
        raise ValueError(f"t_b and b differ in length: {tb.size} vs {xb.size}")
    if rate_hz is None and ta.shape == tb.shape and (ta is tb or np.array_equal(ta, tb)):
        return ta, xa, xb
    lo, hi = max(ta[0], tb[0]), min(ta[-1], tb[-1])
    if not hi > lo:
        raise ValueError(f"streams do not overlap in time: a {ta[0]}..{ta[-1]} s, b {tb[0]}..{tb[-1]} s")
    fs = rate_hz if rate_hz is not None else max(uniform_rate_hz(ta), uniform_rate_hz(tb))
    if not fs > 0:
        raise ValueError(f"rate_hz must be > 0, got {fs}")
    t = lo + np.arange(int(np.floor((hi - lo) * fs)) + 1) / fs
    return t, np.interp(t, ta, xa), np.interp(t, tb, xb)


def window_mask(t_s: np.ndarray, start_s: float, end_s: float) -> np.ndarray:
    """Boolean mask of samples with start_s <= t < end_s."""
    t = np.asarray(t_s)
    return (t >= start_s) & (t < end_s)


def rising_edges(mask: np.ndarray) -> np.ndarray:
    """Indices where a boolean signal goes from False to True (index of the True sample)."""
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 1:
        raise ValueError(f"mask must be 1-D, got shape {m.shape}")
    idx = np.flatnonzero(m[1:] & ~m[:-1]) + 1
    if m.size and m[0]:
        idx = np.r_[0, idx]
    return idx


def true_runs(mask: np.ndarray) -> np.ndarray:
    """(k, 2) array of [start, end) index pairs of the runs where mask is True."""
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 1:
        raise ValueError(f"mask must be 1-D, got shape {m.shape}")
    d = np.diff(np.r_[0, m.view(np.int8), 0])
    return np.column_stack([np.flatnonzero(d == 1), np.flatnonzero(d == -1)])
