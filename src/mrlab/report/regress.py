"""Regression rules, pure: a verdict that passed before on the same rig and fails now
(out_of_spec; a failure without an earlier pass is `no_history`, not a regression), or a
key metric that moved more than a set fraction from the median of the rig's preceding runs."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class DriftRule:
    """A value drifts when |value - median| / max(|median|, floor) > `fraction`, the median
    taken over the `trailing` preceding values; fewer than `min_history` cannot decide."""

    fraction: float = 0.25
    trailing: int = 5
    min_history: int = 3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fraction) and self.fraction > 0):
            raise ValueError(f"drift fraction must be a finite number > 0, got {self.fraction!r}")
        if self.trailing < 1:
            raise ValueError(f"trailing must be >= 1, got {self.trailing!r}")
        if not 1 <= self.min_history <= self.trailing:
            raise ValueError(f"min_history must be in 1..trailing ({self.trailing}), got {self.min_history!r}")


@dataclass(frozen=True)
class Regression:
    """One flagged verdict of one run. `reference` is the threshold (out_of_spec) or the
    trailing median (drift), in the verdict's SI unit."""

    run_id: str
    rig: str
    start_ns: int | None
    check_id: str
    kind: str  # out_of_spec (passed before, fails now) | drift | no_history (fails, never passed)
    value: float | None
    reference: float | None
    unit: str
    reason: str
    new: bool = True  # not failing on this rig in the previous report

    def to_dict(self) -> dict:
        return asdict(self)


def trailing_median(values: np.ndarray, trailing: int, min_history: int) -> tuple[np.ndarray, np.ndarray]:
    """(median, count) of the up to `trailing` finite values before each position.

    `values` is in time order; NaN entries (inconclusive) are skipped as history. Positions
    with fewer than `min_history` prior values get a NaN median."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f"values must be 1-D, got shape {v.shape}")
    if trailing < 1 or min_history < 1:
        raise ValueError(f"trailing and min_history must be >= 1, got {trailing}, {min_history}")
    n = v.size
    med = np.full(n, np.nan)
    count = np.zeros(n, dtype=np.int64)
    finite = np.isfinite(v)
    fin = v[finite]
    if fin.size == 0:
        return med, count
    # k-th finite value sits at rank k; position i sees the finite values of rank < r_i
    rank = np.cumsum(finite) - finite  # finite values strictly before each position
    padded = np.concatenate([np.full(trailing, np.nan), fin])
    windows = np.lib.stride_tricks.sliding_window_view(padded, trailing)  # window j = ranks j-trailing .. j-1
    prior = windows[rank]
    count = np.minimum(rank, trailing)
    ok = count >= min_history
    if ok.any():
        med[ok] = np.nanmedian(prior[ok], axis=1)
    return med, count


def drift(values: np.ndarray, rule: DriftRule, floor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(flags, median, relative change) of each value against its trailing median."""
    if not (math.isfinite(floor) and floor > 0):
        raise ValueError(f"floor must be a finite number > 0, got {floor!r}")
    v = np.asarray(values, dtype=np.float64)
    med, _ = trailing_median(v, rule.trailing, rule.min_history)
    with np.errstate(invalid="ignore"):
        rel = np.abs(v - med) / np.maximum(np.abs(med), floor)
        flags = np.isfinite(rel) & (rel > rule.fraction)
    return flags, med, rel
