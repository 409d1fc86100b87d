"""Small physical models for the accuracy suite, written from first principles and
independent of the simulator (`mrlab.sim`) and of the checks' analysis code: a line as
gain + pure delay + first-order lag (+ optional second-order resonance), play (backlash)
with direction-dependent gain, and sensor noise. Inputs are analytic functions of time,
so delays are exact (no sample rounding)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal as sps

Signal = Callable[[np.ndarray], np.ndarray]  # t_s -> value


@dataclass(frozen=True)
class Line:
    """gain * exp(-s delay) / (1 + s / (2 pi pole_hz)) [* wn^2 / (s^2 + 2 zeta wn s + wn^2)]."""

    pole_hz: float
    delay_s: float
    gain: float = 1.0
    resonance_hz: float | None = None
    damping: float = 0.3

    def response(self, f_hz: np.ndarray) -> np.ndarray:
        """The model's complex frequency response at f_hz."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=np.float64)
        h = self.gain * np.exp(-s * self.delay_s) / (1 + s / (2 * np.pi * self.pole_hz))
        if self.resonance_hz:
            wn = 2 * np.pi * self.resonance_hz
            h = h * wn**2 / (s**2 + 2 * self.damping * wn * s + wn**2)
        return h

    def bandwidth_hz(self) -> float:
        """-3 dB frequency of |H| relative to its DC gain (numerically, for any model)."""
        f = np.geomspace(1e-3, 1e3, 200001)
        m = np.abs(self.response(f)) / abs(self.gain)
        return float(f[np.argmax(m < 1 / np.sqrt(2))])

    def simulate(self, t_s: np.ndarray, x: Signal, *, oversample: int = 8) -> np.ndarray:
        """Output at t_s (uniform) for input x(t), starting at rest at x(t_s[0] - delay).

        The delayed input x(t - delay) is evaluated exactly on a grid `oversample` times
        finer, and the rational part is discretised by first-order hold (exact for an
        input linear between grid points), then sampled back at t_s."""
        t = np.asarray(t_s, dtype=np.float64)
        dt = (t[-1] - t[0]) / (t.size - 1) / oversample
        tf = t[0] + np.arange((t.size - 1) * oversample + 1) * dt
        u = x(tf - self.delay_s)
        # polynomial coefficients, highest power first
        num: NDArray[np.floating] = np.array([self.gain * 2 * np.pi * self.pole_hz])
        den: NDArray[np.floating] = np.array([1.0, 2 * np.pi * self.pole_hz])
        if self.resonance_hz:
            wn = 2 * np.pi * self.resonance_hz
            num = np.polymul(num, [wn**2])
            den = np.polymul(den, [1.0, 2 * self.damping * wn, wn**2])
        bd, ad, _ = sps.cont2discrete((num, den), dt, method="foh")
        bd = np.atleast_1d(np.squeeze(bd))
        zi = sps.lfilter_zi(bd, ad) * u[0]
        y, _ = sps.lfilter(bd, ad, u, zi=zi)
        return y[::oversample]


def play(x: np.ndarray, width: float, *, gain_up: float = 1.0, gain_down: float = 1.0) -> np.ndarray:
    """Backlash of total `width` between x and a follower whose increments are scaled by
    gain_up (x rising) or gain_down (x falling). Starts engaged on the rising side: the
    follower's contact point is x[0] - width / 2."""
    xv = np.asarray(x, dtype=np.float64)
    h = width / 2.0
    contact = xv[0] - h  # position of the follower's contact, in x units
    out = np.empty_like(xv)
    y = 0.0
    for i, v in enumerate(xv.tolist()):
        if v - contact > h:
            y += gain_up * (v - h - contact)
            contact = v - h
        elif contact - v > h:
            y -= gain_down * (contact - (v + h))
            contact = v + h
        out[i] = y
    return out + (xv[0] - h)


def noise(rng: np.random.Generator, n: int, sigma: float) -> np.ndarray:
    """White Gaussian sensor noise (zeros when sigma is 0)."""
    return rng.normal(0.0, sigma, n) if sigma > 0 else np.zeros(n)


def chirp(f0_hz: float, f1_hz: float, duration_s: float, amplitude: float, *, method: str = "linear",
          lead_s: float = 2.0, offset: float = 0.0) -> Signal:
    """A sweep f0 -> f1 over `duration_s` starting at rest after `lead_s`, holding before
    and after (as a rig logs it): sin of the swept phase, so position starts at 0."""

    def x(t: np.ndarray) -> np.ndarray:
        tt = np.clip(np.asarray(t, dtype=np.float64) - lead_s, 0.0, duration_s)
        if method == "linear":
            ph = 2 * np.pi * (f0_hz * tt + (f1_hz - f0_hz) * tt**2 / (2 * duration_s))
        elif method == "log":
            k = (f1_hz / f0_hz) ** (1 / duration_s)
            ph = 2 * np.pi * f0_hz * (k**tt - 1) / np.log(k)
        else:
            raise ValueError(f"method: 'linear' or 'log', got {method!r}")
        return offset + amplitude * np.sin(ph)

    return x


def ramp_steps(levels: np.ndarray, *, hold_s: float, ramp_s: float, lead_s: float = 1.0) -> tuple[Signal, float]:
    """Piecewise-linear staircase visiting `levels`: a `ramp_s` move then a `hold_s` hold
    per level, after a `lead_s` hold at levels[0]. Returns (x(t), duration_s)."""
    lv = np.asarray(levels, dtype=np.float64)
    knots_t = [0.0, lead_s]
    knots_x = [lv[0], lv[0]]
    t = lead_s
    for v in lv[1:]:
        t += ramp_s
        knots_t.append(t)
        knots_x.append(v)
        t += hold_s
        knots_t.append(t)
        knots_x.append(v)
    kt, kx = np.array(knots_t), np.array(knots_x)
    return (lambda tq: np.interp(tq, kt, kx)), float(t)


def trapezoid(p2p: float, period_s: float, *, rise_frac: float = 0.25, lead_s: float = 1.0, offset: float = 0.0) -> Signal:
    """Trapezoid wave of peak-to-peak `p2p`: rise over rise_frac of the period, hold,
    fall, hold; starts at its low level after `lead_s`."""

    def x(t: np.ndarray) -> np.ndarray:
        ph = (np.clip(np.asarray(t, dtype=np.float64) - lead_s, 0.0, None) / period_s) % 1.0
        up = np.clip(ph / rise_frac, 0, 1) - np.clip((ph - 0.5) / rise_frac, 0, 1)
        return offset - p2p / 2 + p2p * up

    return x
