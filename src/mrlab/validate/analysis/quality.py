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
    """Samples stuck at the column's extreme value in runs of at least `min_run`;
    `saturated` only when the rest of the signal moves (a noise-free simulated hold at its
    maximum is not a clipped sensor, and a constant column is not judged)."""

    saturated: bool
    fraction: float  # samples in flat runs at an extreme / all samples
    level: float  # the extreme value it sticks at (NaN if none)
    longest_run: int
    still_fraction: float  # fraction of zero sample-to-sample changes away from the extremes


def saturation(x: np.ndarray, *, min_run: int = 20, max_still_fraction: float = 0.1) -> Saturation:
    """Detect a flat top: exact-constant runs (>= min_run samples) at max(x) or min(x)
    while the signal elsewhere changes on at least 1 - max_still_fraction of samples."""
    v = _as_1d("x", x)
    if min_run < 2:
        raise ValueError(f"min_run must be >= 2, got {min_run}")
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
        long = runs[lens >= min_run]
        for a, b in long:
            stuck[a:b] = True
        frac = float((lens[lens >= min_run]).sum() / v.size)
        if frac > best[0]:
            best = (frac, float(level), int(lens.max()))
    d = np.diff(v) == 0
    away = ~(stuck[1:] | stuck[:-1])
    still = float(np.count_nonzero(d & away) / max(1, np.count_nonzero(away)))
    sat = best[0] > 0 and still < max_still_fraction
    return Saturation(bool(sat), best[0], best[1], best[2], still)
