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
    """Samples stuck exactly at the column's extreme (see `saturation` for the rules);
    `fraction` counts them only where they pile up like a clipped sensor."""

    saturated: bool
    fraction: float  # samples in flat runs at either extreme / all samples
    level: float  # the extreme it sticks at most (NaN if none)
    longest_run: int
    noise_rel: float  # noise sigma estimate away from the flats / range


def saturation(x: np.ndarray, *, min_run: int = 20, noise_floor: float = 1e-5, pileup: float = 10.0,
               min_away: int = 100) -> Saturation:
    """Detect a flat top: the signal piles up exactly at max(x) or min(x).

    Saturated at an extreme when (1) it holds that exact value for runs of at least
    `min_run` samples, (2) it holds it `pileup` times more often than the next three
    distinct values (quantised smooth signals dwell at their peak level only a few times
    longer than at its neighbours; a clipped one piles everything beyond the limit there),
    (3) the signal elsewhere carries noise: the median |4th difference| / sqrt(70) (a
    noise sigma, blind to smooth motion) above `noise_floor` of its range, and it rarely
    repeats a value exactly (noise-free simulated or commanded flats are not clipping),
    judged on at least `min_away` (and 5 x min_run) samples off the flats, else the noise
    is unknown and the column is not called saturated, and (4) the level is not exactly 0
    (a rest or zero-filled field).
    """
    v = _as_1d("x", x)
    if min_run < 2:
        raise ValueError(f"min_run must be >= 2, got {min_run}")
    if not noise_floor > 0:
        raise ValueError(f"noise_floor must be > 0, got {noise_floor}")
    if not pileup > 1:
        raise ValueError(f"pileup must be > 1, got {pileup}")
    v = v[np.isfinite(v)]
    if v.size < min_run or v.max() == v.min():  # a constant column says nothing about clipping
        return Saturation(False, 0.0, float("nan"), 0, float("nan"))
    best = (0.0, float("nan"), 0)
    total = 0.0
    stuck = np.zeros(v.size, dtype=bool)
    for level, beyond in ((v.max(), v < v.max()), (v.min(), v > v.min())):
        if level == 0.0:
            continue
        at = v == level
        runs = true_runs(at)
        lens = runs[:, 1] - runs[:, 0]
        keep = lens >= min_run
        if not np.any(keep):
            continue
        others = v[beyond]
        near = np.unique(others)[-3:] if level == v.max() else np.unique(others)[:3]
        n_near = np.mean([np.count_nonzero(others == u) for u in near]) if near.size else 0.0
        if np.count_nonzero(at) < pileup * max(n_near, 1.0):
            continue
        for a, b in runs[keep]:
            stuck[max(0, a - 2) : b + 2] = True
        frac = float(lens[keep].sum() / v.size)
        total += frac
        if frac > best[0]:
            best = (frac, float(level), int(lens.max()))
    # noise: the 4th difference removes smooth motion (~(w dt)^4) but keeps white noise
    # (std sqrt(70) sigma); the median ignores the sparse corners of steps and ramps.
    # Judged only on enough samples off the flats: a still, noise-free channel that moves
    # a few times (an IMU quaternion of a stuck slave) leaves only its steps there, which
    # look like noise, not a sensor's noise floor
    d4 = np.diff(v, 4)
    away = ~(stuck[:-4] | stuck[4:])
    enough = int(np.count_nonzero(away)) >= max(min_away, 5 * min_run)
    noise = float(np.median(np.abs(d4[away])) / np.sqrt(70) / np.ptp(v)) if enough else 0.0
    d1 = np.diff(v)
    away1 = ~(stuck[:-1] | stuck[1:])
    repeats = float(np.mean(d1[away1] == 0)) if enough else 1.0
    sat = best[0] > 0 and noise > noise_floor and repeats < 0.5
    return Saturation(bool(sat), total, best[1], best[2], noise)
