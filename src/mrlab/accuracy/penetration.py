"""Assisted penetration kind (C1) of the accuracy suite: trials of a needle pushed through a
skin phantom, unassisted and with the motor master oscillating at 20 Hz; the load rises
from contact to a peak, falls at the puncture to the shaft friction. The assisted peak is
lower by a set reduction; line 3's pressure is load / piston area plus the ripple the
motor master pumps, the deflection proportional to the load. Truth: each reduction
1 - mean assisted / mean unassisted of the model's (noise-free) trial quantities.

Grid: reductions 0.1-0.5, 1-3 trials of each mode, noise 0-3x nominal, 500 Hz-2 kHz.
Must-not-pass: assisted at 5 Hz (C1 states the 20 Hz mode), no unassisted trial, no
reduction at all (the force reductions fail), pure noise.
"""

from __future__ import annotations

import itertools

import numpy as np

from mrlab.accuracy import physics
from mrlab.accuracy.case import Case, Expect, Sample
from mrlab.accuracy.rigcsv import write_csv
from mrlab.constants import NEEDLE_PISTON_AREA_M2
from mrlab.units import PSI_PA

PEAK_N = 1.97  # C1 (SPECS.md): unassisted peak load before puncture
AREA_M2 = NEEDLE_PISTON_AREA_M2  # G6: the model's line-3 piston
NOISE_N, NOISE_PA, NOISE_DEFL_M = 5e-3, 0.03 * PSI_PA, 5e-6  # nominal sensor noise (sigma)
TRIAL_S, RISE_S, CONTACT_S = 3.0, 1.0, 0.5
PE = "penetration"
SI = {"needle_force": "n", "line3": "pa", "needle_deflection": "m", "motor_z": "m", "master_z": "m", "slave_z": "m"}
REDUCTIONS = ("peak_force_reduction", "mean_force_reduction", "mean_pressure_reduction", "deflection_reduction")


def _peaks(reduction: float, n_base: int, n_assist: int) -> tuple[list[float], list[float]]:
    """Trial peaks: unassisted around PEAK_N, assisted lower by `reduction` (+-2 % trial spread)."""
    spread = (0.0, 0.02, -0.02)
    base = [PEAK_N * (1 + spread[k % 3]) for k in range(n_base)]
    assist = [PEAK_N * (1 - reduction) * (1 - spread[k % 3]) for k in range(n_assist)]
    return base, assist


def _case(i: int, red: float, n_each: int, noise_x: float, rate: float, *, quick: bool) -> Case:
    base, assist = _peaks(red, n_each, n_each)
    true_red = 1 - np.mean(assist) / np.mean(base)
    truth = {f"{PE}.{n}": Expect(float(true_red), abs_tol=0.03) for n in REDUCTIONS}
    region = f"{n_each} trial(s) each, noise {'3x' if noise_x > 1 else '0-1x'}"
    return Case(kind=PE, name=f"pen-{i:03d}-r{red:g}-x{n_each}-n{noise_x:g}-{rate:g}hz", region=region,
                params={"trials": [(p, 0.0) for p in base] + [(p, 20.0) for p in assist], "noise_x": noise_x, "rate_hz": rate},
                truth=truth, quick=quick, seed=6000 + i)


def _cases() -> list[Case]:
    out = []
    reds, counts, noises, rates = (0.1, 0.35, 0.5), (1, 2, 3), (0.0, 1.0, 3.0), (500.0, 1000.0, 2000.0)
    quick = {(0.35, 1, 1.0), (0.5, 2, 3.0), (0.1, 3, 0.0)}
    for i, (r, c, n) in enumerate(itertools.product(reds, counts, noises)):
        out.append(_case(i, r, c, n, rates[i % 3], quick=(r, c, n) in quick))
    return out


def _nonsense_cases() -> list[Case]:
    def mk(name, trials, status, nmp=REDUCTIONS, noise=False):
        return Case(kind=PE, name=name, region="must not pass", params={"trials": trials, "noise_x": 1.0, "rate_hz": 1000.0,
                                                                          "pure_noise": noise},
                    status={f"{PE}.{k}": v for k, v in status.items()}, must_not_pass=tuple(f"{PE}.{n}" for n in nmp),
                    quick=True, seed=6900 + len(name))
    inc = dict.fromkeys(REDUCTIONS, "inconclusive")
    return [
        mk("pen-assist-at-5hz", [(PEAK_N, 0.0), (1.2, 5.0)], inc),
        mk("pen-no-unassisted-trial", [(1.2, 20.0), (1.25, 20.0)], inc),
        mk("pen-no-reduction", [(PEAK_N, 0.0), (PEAK_N, 20.0)], {"mean_force_reduction": "fail"},
           nmp=("mean_force_reduction", "mean_pressure_reduction", "deflection_reduction")),
        mk("pen-pure-noise", [], inc, noise=True),
    ]


def _signals(p: dict, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    rate, trials, nx = p["rate_hz"], p["trials"], p["noise_x"]
    n = int(round((1.0 + max(len(trials), 2) * TRIAL_S) * rate))
    t = np.arange(n) / rate
    f = np.zeros(n)
    motor = np.zeros(n)
    ripple = np.zeros(n)
    for k, (peak, hz) in enumerate(trials):
        t0 = 1.0 + k * TRIAL_S
        tau = t - (t0 + CONTACT_S)
        rise = (tau >= 0) & (tau < RISE_S)
        f = np.where(rise, peak * tau / RISE_S, f)
        f = np.where((tau >= RISE_S) & (tau < RISE_S + 1.0), 0.2, f)  # shaft friction after the puncture
        if hz > 0:
            seg = (t >= t0) & (t < t0 + TRIAL_S - 0.5)
            motor = np.where(seg, 1.2e-3 * np.sin(2 * np.pi * hz * (t - t0)), motor)
            ripple = np.where(seg, 800.0 * np.sin(2 * np.pi * hz * (t - t0)), ripple)
    if p.get("pure_noise"):
        f = np.abs(physics.noise(rng, n, 0.3))
    z = 0.045 * np.clip(t - 1.0, 0, None) % 0.05
    return t, {
        "needle_force": f + physics.noise(rng, n, nx * NOISE_N),
        "line3": f / AREA_M2 + ripple + physics.noise(rng, n, nx * NOISE_PA),
        "needle_deflection": f * 1e-3 + physics.noise(rng, n, nx * NOISE_DEFL_M),
        "motor_z": motor + physics.noise(rng, n, nx * 2e-6),
        "master_z": z, "slave_z": z,
    }


def cases() -> list[Case]:
    """The penetration grid and the must-not-pass logs."""
    return _cases() + _nonsense_cases()


def generate(case: Case) -> Sample:
    rng = np.random.default_rng(case.seed)
    t, cols = _signals(dict(case.params), rng)
    return Sample(write_csv(t, cols, rng=rng, si_units=SI), f"{case.name}.csv", {"kind": case.kind})
