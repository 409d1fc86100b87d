"""Known-truth grid for the C2 crossing estimator (analysis.crossing) behind a causal
detector: a pressure ramp of known slope and curvature crosses sigma at a known time,
with white sensor noise of known sd, sampled at a known rate; the fault is raised by the
session's own detector (`sim.control.PressureFaultMonitor`, 50 Hz low-pass), so the true
latency is what that filter makes it. `python tests/validate/crossing_grid.py`
prints the full grid's accuracy table (docs/accuracy-crossing.md)."""

from __future__ import annotations

import itertools
import math
import sys
from dataclasses import dataclass

import numpy as np

from mrlab.constants import FAULT_SIGMA_PSI
from mrlab.sim.control import PressureFaultMonitor
from mrlab.units import PSI_PA
from mrlab.validate.analysis.crossing import first_crossing

SIGMA_PA = FAULT_SIGMA_PSI * PSI_PA
T_CROSS_S = 4.0
MAX_SE_S = 0.0025  # the v2 spec's gate on the crossing's se (max_cross_se_s)
SLOPES_PSI_S = (0.4, 2.0, 10.0)  # the issue-13 bench ramp .. the simulator's 45 ft push
CURVATURES = (-0.5, 0.0, 0.5, 2.0)  # d(slope)/dt / slope, 1/s: decelerating .. accelerating
NOISES_PSI = (0.0, 0.01, 0.03)
RATES_HZ = (250.0, 1000.0, 2000.0)


@dataclass(frozen=True)
class Outcome:
    slope_psi_s: float
    curvature_per_s: float
    noise_psi: float
    rate_hz: float
    seed: int
    true_latency_s: float  # detector's fault time - the noise-free crossing
    latency_s: float  # estimated (nan: refused)
    se_s: float
    method: str


def ramp_pa(t: np.ndarray, slope_psi_s: float, curvature_per_s: float) -> np.ndarray:
    """sigma + s u + (k s / 2) u^2 with u = t - T_CROSS_S, flat before its minimum (the push
    starting), never below 0 gauge."""
    s, k = slope_psi_s * PSI_PA, curvature_per_s * slope_psi_s * PSI_PA
    u = t - T_CROSS_S
    if k > 0:
        u = np.maximum(u, -s / k)  # the slope s + k u is 0 there: the push starts
    p = SIGMA_PA + s * u + 0.5 * k * u * u
    return np.maximum(p, 0.0)


def run_case(slope_psi_s: float, curvature_per_s: float, noise_psi: float, rate_hz: float, seed: int) -> Outcome:
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, T_CROSS_S + 0.5, 1.0 / rate_hz)
    p = ramp_pa(t, slope_psi_s, curvature_per_s) + rng.normal(0.0, noise_psi * PSI_PA, t.size)
    det = PressureFaultMonitor(SIGMA_PA, lines=(0,))
    dt = 1.0 / rate_hz
    k_fault = next((k for k in range(t.size) if det.update((p[k], 0.0, 0.0), dt)), None)
    if k_fault is None:
        raise AssertionError("the detector never fired: the case is mis-built")
    t_fault = float(t[k_fault])
    c = first_crossing(t, np.abs(p), SIGMA_PA, end_s=t_fault)
    lat, se, how = (math.nan, math.inf, "none") if c is None else (t_fault - c.t_s, c.se_s, c.method)
    if se > MAX_SE_S:
        lat = math.nan  # the check says inconclusive
    return Outcome(slope_psi_s, curvature_per_s, noise_psi, rate_hz, seed, t_fault - T_CROSS_S, lat, se, how)


def grid(seeds: int = 3, slopes=SLOPES_PSI_S, curvatures=CURVATURES, noises=NOISES_PSI, rates=RATES_HZ) -> list[Outcome]:
    return [run_case(s, k, n, r, seed) for s, k, n, r, seed in itertools.product(slopes, curvatures, noises, rates, range(seeds))]


def table(outs: list[Outcome]) -> str:
    """Markdown: per (slope, curvature, noise) the conclusive share, the cases where the
    filtered detector fired on noise before the smooth crossing (true latency < 0: reported
    as >= 0), the error (estimate - truth) over the others, and the smallest estimate."""
    rows = ["| ramp psi/s | curvature 1/s | noise psi | n | conclusive | fired on noise | bias ms | sd ms | "
            "max abs ms | min estimate ms |", "|---|---|---|---|---|---|---|---|---|---|"]
    keys = sorted({(o.slope_psi_s, o.curvature_per_s, o.noise_psi) for o in outs})
    for s, k, n in keys:
        sel = [o for o in outs if (o.slope_psi_s, o.curvature_per_s, o.noise_psi) == (s, k, n)]
        ok = [o for o in sel if math.isfinite(o.latency_s)]
        early = [o for o in ok if o.true_latency_s < 0]
        e = np.array([o.latency_s - o.true_latency_s for o in ok if o.true_latency_s >= 0]) * 1e3
        err = [f"{e.mean():+.3f}", f"{e.std():.3f}", f"{np.abs(e).max():.3f}"] if e.size else ["-"] * 3
        low = f"{min(o.latency_s for o in ok) * 1e3:.3f}" if ok else "-"
        rows.append(f"| {s:g} | {k:+g} | {n:g} | {len(sel)} | {len(ok)} | {len(early)} | " + " | ".join(err) + f" | {low} |")
    return "\n".join(rows)


if __name__ == "__main__":
    outs = grid(seeds=int(sys.argv[1]) if len(sys.argv) > 1 else 5)
    print(table(outs))
