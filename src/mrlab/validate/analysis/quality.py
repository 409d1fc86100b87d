"""Signal quality: non-finite samples and flat-topped (saturated) sensors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrlab.validate.analysis.timebase import _as_1d, true_runs


def nonfinite_fraction(x: np.ndarray) -> float:
    """Fraction of samples that are NaN or infinite."""
    v = _as_1d("x", x)
    return float(np.count_nonzero(~np.isfinite(v)) / v.size) if v.size else 0.0


@dataclass(frozen=True)
class Saturation:
    """Samples stuck exactly at the column's extreme in runs of at least `min_run`.
    `saturated` only when the rest of the signal carries sensor noise: a noise-free
    (simulated or commanded) waveform with flat tops, like a trapezoid, is not a clipped
    sensor, and a constant column is not judged."""

    saturated: bool
    fraction: float  # samples in flat runs at an extreme / all samples
    level: float  # the extreme value it sticks at (NaN if none)
    longest_run: int
    noise_rel: float  # median |5-sample high-pass residual| away from the flats / range


def saturation(x: np.ndarray, *, min_run: int = 20, noise_floor: float = 1e-5) -> Saturation:
    """Detect a flat top: exact-constant runs (>= min_run samples) at max(x) or min(x),
    in a signal whose median |residual| about a 5-sample moving average exceeds
    `noise_floor` of its range elsewhere (real sensors are noisy; clipping removes that noise)."""
    v = _as_1d("x", x)
    if min_run < 2:
        raise ValueError(f"min_run must be >= 2, got {min_run}")
    if not noise_floor > 0:
        raise ValueError(f"noise_floor must be > 0, got {noise_floor}")
    v = v[np.isfinite(v)]
    if v.size < min_run or v.max() == v.min():  # a constant column says nothing about clipping
        return Saturation(False, 0.0, float("nan"), 0, float("nan"))
    best = (0.0, float("nan"), 0)
    stuck = np.zeros(v.size, dtype=bool)
    for level in (v.max(), v.min()):
        runs = true_runs(v == level)
        if runs.size == 0:
            continue
        lens = runs[:, 1] - runs[:, 0]
        keep = lens >= min_run
        for a, b in runs[keep]:
            stuck[max(0, a - 2) : b + 2] = True
        frac = float(lens[keep].sum() / v.size)
        if frac > best[0]:
            best = (frac, float(level), int(lens.max()))
    c = np.cumsum(np.r_[0.0, v])
    resid = v[2:-2] - (c[5:] - c[:-5]) / 5.0
    away = ~stuck[2:-2]
    # median, not rms: the corners of noise-free steps and ramps are sparse, noise is not
    noise = float(np.median(np.abs(resid[away])) / np.ptp(v)) if np.any(away) else 0.0
    sat = best[0] > 0 and noise > noise_floor
    return Saturation(bool(sat), best[0], best[1], best[2], noise)
