"""Synthetic signals with known answers for the validation tests (pure numpy)."""

from __future__ import annotations

import numpy as np
from scipy import signal as sps


def first_order_delay(x: np.ndarray, rate_hz: float, pole_hz: float, delay_s: float, gain: float = 1.0) -> np.ndarray:
    """x through gain * e^{-s delay} / (1 + s / (2 pi pole_hz)), exact discretisation."""
    a = np.exp(-2 * np.pi * pole_hz / rate_hz)
    d = int(round(delay_s * rate_hz))
    xd = np.r_[np.full(d, x[0]), x[: x.size - d]]
    zi = sps.lfilter_zi([gain * (1 - a)], [1, -a]) * xd[0]
    y, _ = sps.lfilter([gain * (1 - a)], [1, -a], xd, zi=zi)
    return y


def chirp(t_s: np.ndarray, f0_hz: float, f1_hz: float, amplitude: float) -> np.ndarray:
    """Linear sweep f0 -> f1 over the span of t_s."""
    return amplitude * sps.chirp(t_s, f0=f0_hz, t1=t_s[-1], f1=f1_hz, method="linear")


def backlash(x: np.ndarray, width: float) -> np.ndarray:
    """Play (dead zone) of total `width`: the output moves only after the input has
    taken up the slack. Starts engaged on the compression side."""
    out = np.empty_like(x)
    y = x[0] - width / 2
    h = width / 2
    for i, v in enumerate(x):  # test helper only: clarity over speed
        if v - y > h:
            y = v - h
        elif y - v > h:
            y = v + h
        out[i] = y
    return out


def staircase(
    rate_hz: float,
    *,
    step_m: float = 1e-3,
    n_steps: int = 40,
    hold_s: float = 1.0,
    ramp_s: float = 0.1,
    cycles: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Master staircase: n_steps up by step_m then n_steps down, `cycles` times; each
    step a `ramp_s` linear ramp followed by a `hold_s` hold; starts with a hold at 0."""
    per = int(round((hold_s + ramp_s) * rate_hz))
    nr = int(round(ramp_s * rate_hz))
    seq = [0]
    for _ in range(cycles):
        seq += list(range(1, n_steps + 1)) + list(range(n_steps - 1, -1, -1))
    levels = np.array(seq, dtype=float) * step_m
    first = np.full(int(round(hold_s * rate_hz)), levels[0])
    parts = [first]
    for a, b in zip(levels[:-1], levels[1:]):
        seg = np.full(per, b)
        seg[:nr] = a + (b - a) * (np.arange(1, nr + 1) / nr)
        parts.append(seg)
    x = np.concatenate(parts)
    return np.arange(x.size) / rate_hz, x


def trapezoid(t_s: np.ndarray, *, pk_pk: float, period_s: float, ramp_frac: float = 0.25) -> np.ndarray:
    """Symmetric trapezoid between -pk_pk/2 and +pk_pk/2: ramps take ramp_frac of the period each."""
    ph = (t_s / period_s) % 1.0
    r = ramp_frac
    hold = 0.5 - r
    up = np.clip(ph / r, 0, 1)
    down = np.clip((ph - r - hold) / r, 0, 1)
    return pk_pk * (up - down) - pk_pk / 2
