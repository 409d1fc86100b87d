"""Reference waveforms as pure functions of time (numpy arrays in, arrays out, SI)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def _positive(name: str, v: float) -> float:
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive number, got {v!r}")
    return float(v)


def smoothstep(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """0 -> 1 over u in [0, 1] with zero slope at both ends (cubic), clipped outside."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def staircase(t_s: NDArray[np.float64], *, start_m: float, step_m: float, n_steps: int, period_s: float,
              move_s: float, t0_s: float = 0.0) -> NDArray[np.float64]:
    """Bidirectional staircase: n_steps of step_m away from start_m, then n_steps back.

    Each step moves in `move_s` (smooth) and holds for period_s - move_s.
    """
    _positive("period_s", period_s)
    _positive("move_s", move_s)
    if move_s >= period_s:
        raise ValueError(f"move_s ({move_s}) must be shorter than period_s ({period_s})")
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    t = np.asarray(t_s, dtype=float) - t0_s
    k = np.floor(t / period_s)
    frac = smoothstep((t - k * period_s) / move_s)
    k = np.clip(k, 0, 2 * n_steps)
    # level index after step k (k = 0 .. 2n-1): up for k < n, down after
    lev = np.where(k < n_steps, k + frac, 2 * n_steps - k - frac)
    lev = np.where(k >= 2 * n_steps, 0.0, lev)
    lev = np.where(t < 0, 0.0, lev)
    return start_m + step_m * lev


def trapezoid(t_s: NDArray[np.float64], *, low_m: float, high_m: float, period_s: float, t0_s: float = 0.0) -> NDArray[np.float64]:
    """Trapezoid between low and high: quarter-period rise, hold, fall, hold."""
    _positive("period_s", period_s)
    t = np.asarray(t_s, dtype=float) - t0_s
    ph = np.mod(t, period_s) / period_s
    up = np.clip(ph * 4, 0, 1)
    down = np.clip((ph - 0.5) * 4, 0, 1)
    y = low_m + (high_m - low_m) * (up - down)
    return np.where(t < 0, low_m, y)


def log_chirp(t_s: NDArray[np.float64], *, f0_hz: float, f1_hz: float, sweep_s: float, amplitude: float,
              t0_s: float = 0.0, taper_s: float = 2.0) -> NDArray[np.float64]:
    """Logarithmic sine sweep f0 -> f1 over `sweep_s`, repeated, with a cosine fade-in
    and fade-out of `taper_s` at the run's start and end of the first/last sweep."""
    _positive("f0_hz", f0_hz)
    _positive("f1_hz", f1_hz)
    _positive("sweep_s", sweep_s)
    t = np.asarray(t_s, dtype=float) - t0_s
    tl = np.mod(np.maximum(t, 0.0), sweep_s)
    k = np.log(f1_hz / f0_hz) / sweep_s
    phase = 2 * np.pi * f0_hz * (np.exp(k * tl) - 1) / k
    y = amplitude * np.sin(phase)
    fade = smoothstep(t / taper_s) if taper_s > 0 else (t >= 0).astype(float)
    return np.where(t < 0, 0.0, y * fade)


def chirp_band(t_s: NDArray[np.float64], *, f0_hz: float, f1_hz: float, amplitude: float, seed: int = 0,
               n_tones: int = 40, t0_s: float = 0.0, taper_s: float = 2.0) -> NDArray[np.float64]:
    """Band-limited multisine: n_tones log-spaced in [f0, f1], random phases (seeded),
    scaled so the peak is `amplitude`."""
    _positive("f0_hz", f0_hz)
    _positive("f1_hz", f1_hz)
    t = np.asarray(t_s, dtype=float) - t0_s
    rng = np.random.default_rng(seed)
    f = np.geomspace(f0_hz, f1_hz, n_tones)
    ph = rng.uniform(0, 2 * np.pi, n_tones)
    y = np.zeros_like(t)
    for fi, p in zip(f, ph):
        y += np.sin(2 * np.pi * fi * t + p)
    y *= amplitude / np.max(np.abs(y))
    fade = smoothstep(t / taper_s) if taper_s > 0 else 1.0
    return np.where(t < 0, 0.0, y * fade)


def ramp_hold(t_s: NDArray[np.float64], points: list[tuple[float, float]]) -> NDArray[np.float64]:
    """Piecewise-linear profile through (t_s, value) points, held at both ends."""
    if len(points) < 1:
        raise ValueError("points must not be empty")
    ts = np.array([p[0] for p in points], dtype=float)
    if np.any(np.diff(ts) < 0):
        raise ValueError("points must be in time order")
    y: NDArray[np.float64] = np.interp(np.asarray(t_s, dtype=float), ts, [p[1] for p in points])
    return y
