"""Plateaus, steps and staircases in a position signal.

A staircase protocol moves in steps and holds between them; the holds carry the settled
values (immune to transmission lag), the steps carry sizes and directions, and the
direction changes are the reversals where dead zones show.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mrlab.validate.analysis.timebase import _as_1d, true_runs, uniform_rate_hz


@dataclass(frozen=True)
class Plateau:
    """A hold: samples [start, end) where the signal is still; `level` is their median."""

    start: int
    end: int
    t_start_s: float
    t_end_s: float
    level: float

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s


@dataclass(frozen=True)
class Step:
    """A move between two consecutive plateaus `before` and `after` (indices into plateaus)."""

    before: int
    after: int
    size: float  # level(after) - level(before), signed
    t_s: float  # time the move starts (end of the `before` plateau)


@dataclass(frozen=True)
class Run:
    """Consecutive steps in one direction: plateaus first..last (inclusive), direction +-1."""

    direction: int
    first: int
    last: int


@dataclass(frozen=True)
class Staircase:
    """A segmented staircase: plateaus, the steps between them, and monotonic runs.

    `reversals` are the plateau indices at which the direction changes (the turning holds).
    """

    plateaus: list[Plateau]
    steps: list[Step]
    runs: list[Run]
    reversals: list[int]

    @property
    def levels(self) -> np.ndarray:
        return np.array([p.level for p in self.plateaus])


def moving_average(x: np.ndarray, n: int) -> NDArray[np.float64]:
    """Centered moving average over n samples (n odd >= 1), edges padded with end values."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if n == 1:
        return np.asarray(x, dtype=np.float64)
    n |= 1
    h = n // 2
    xp = np.pad(np.asarray(x, dtype=np.float64), h, mode="edge")
    c = np.cumsum(np.concatenate([[0.0], xp]), dtype=np.float64)
    return (c[n:] - c[:-n]) / n


def speed(t_s: np.ndarray, x: np.ndarray, *, smooth_s: float) -> NDArray[np.float64]:
    """|dx/dt| from a central difference over `smooth_s`, after smoothing over `smooth_s`."""
    t, v = _as_1d("t_s", t_s), _as_1d("x", x)
    if t.shape != v.shape:
        raise ValueError(f"t_s and x differ in length: {t.size} vs {v.size}")
    if smooth_s <= 0:
        raise ValueError(f"smooth_s must be > 0, got {smooth_s}")
    fs = uniform_rate_hz(t)
    n = max(1, int(round(smooth_s * fs)))
    xs = moving_average(v, n)
    h = max(1, n // 2)
    out = np.empty_like(xs)
    out[h:-h] = (xs[2 * h :] - xs[: -2 * h]) / (t[2 * h :] - t[: -2 * h])
    out[:h] = out[h] if xs.size > 2 * h else 0.0
    out[-h:] = out[-h - 1] if xs.size > 2 * h else 0.0
    return np.abs(out)


def detect_plateaus(
    t_s: np.ndarray,
    x: np.ndarray,
    *,
    speed_tol: float,
    min_duration_s: float,
    smooth_s: float = 0.05,
) -> list[Plateau]:
    """Holds of x: runs where |dx/dt| < speed_tol (units of x per s) lasting at least
    `min_duration_s`, trimmed by `smooth_s` at each end so the smoothing cannot leak the
    neighbouring moves into them.

    >>> t = np.arange(3000) / 1000.0
    >>> x = np.where(t < 1.5, 0.0, 1e-3)
    >>> [round(p.level, 6) for p in detect_plateaus(t, x, speed_tol=1e-3, min_duration_s=0.5)]
    [0.0, 0.001]
    """
    if speed_tol <= 0:
        raise ValueError(f"speed_tol must be > 0, got {speed_tol}")
    if min_duration_s <= 0:
        raise ValueError(f"min_duration_s must be > 0, got {min_duration_s}")
    t, v = _as_1d("t_s", t_s, finite=True), _as_1d("x", x, finite=True)
    sp = speed(t, v, smooth_s=smooth_s)
    fs = uniform_rate_hz(t)
    trim = int(round(smooth_s * fs / 2))
    out: list[Plateau] = []
    for a, b in true_runs(sp < speed_tol):
        a2, b2 = (a + trim if a > 0 else a), (b - trim if b < v.size else b)
        if b2 - a2 < 2 or t[b2 - 1] - t[a2] < min_duration_s:
            continue
        out.append(Plateau(int(a2), int(b2), float(t[a2]), float(t[b2 - 1]), float(np.median(v[a2:b2]))))
    return out


def merge_plateaus(t_s: np.ndarray, x: np.ndarray, plateaus: list[Plateau], *, min_step: float) -> list[Plateau]:
    """Join consecutive plateaus whose levels differ by less than `min_step` (a hold split
    by a noise burst), re-taking the median over the joined span."""
    if min_step <= 0:
        raise ValueError(f"min_step must be > 0, got {min_step}")
    v = np.asarray(x)
    out: list[Plateau] = []
    for p in plateaus:
        if out and abs(p.level - out[-1].level) < min_step:
            q = out[-1]
            out[-1] = Plateau(q.start, p.end, q.t_start_s, p.t_end_s, float(np.median(v[q.start : p.end])))
        else:
            out.append(p)
    return out


def steps_between(plateaus: list[Plateau], *, min_step: float) -> list[Step]:
    """Steps between consecutive plateaus whose levels differ by at least `min_step`."""
    out = []
    for i in range(len(plateaus) - 1):
        d = plateaus[i + 1].level - plateaus[i].level
        if abs(d) >= min_step:
            out.append(Step(i, i + 1, float(d), plateaus[i].t_end_s))
    return out


def segment_staircase(
    t_s: np.ndarray,
    x: np.ndarray,
    *,
    min_step: float,
    speed_tol: float,
    min_hold_s: float,
    smooth_s: float = 0.05,
) -> Staircase:
    """Plateaus, steps, monotonic runs and reversals of a staircase in x.

    `min_step` (units of x) separates a real step from hold noise; `speed_tol` (x per s)
    decides which samples are still; holds shorter than `min_hold_s` are ignored.
    """
    p = detect_plateaus(t_s, x, speed_tol=speed_tol, min_duration_s=min_hold_s, smooth_s=smooth_s)
    p = merge_plateaus(t_s, x, p, min_step=min_step)
    steps = steps_between(p, min_step=min_step)
    runs: list[Run] = []
    for s in steps:
        d = 1 if s.size > 0 else -1
        if runs and runs[-1].direction == d and runs[-1].last == s.before:
            runs[-1] = Run(d, runs[-1].first, s.after)
        else:
            runs.append(Run(d, s.before, s.after))
    reversals = [runs[i + 1].first for i in range(len(runs) - 1) if runs[i + 1].first == runs[i].last]
    return Staircase(p, steps, runs, reversals)


def settled_mean(x: np.ndarray, plateau: Plateau, *, tail: float = 0.5) -> float:
    """Mean of x over the last `tail` fraction of a plateau: the settled value."""
    if not 0 < tail <= 1:
        raise ValueError(f"tail must be in (0, 1], got {tail}")
    a = plateau.end - max(1, int(round((plateau.end - plateau.start) * tail)))
    return float(np.mean(np.asarray(x)[a : plateau.end]))
