"""Virtual fixture kind (C2) of the accuracy suite: the operator pushes a line's pressure
up a ramp through sigma; the rig raises its fault flag a known latency after the true
crossing, switches the servos to the pressure loop (logged or not) and regulates |P| to
0 gauge while the motor master mirrors the human master. Truth from the model: the fault
latency and switch latency to the logged sample times, the pressure at the fault.

Grid: ramp 0.2-2 psi/s, noise 0-3x nominal (0.03 psi), latency 0-80 ms, 100 Hz-2 kHz,
with and without the pressure-loop column. Where the crossing cannot be timed to 5 ms (the
fit's standard error ~ 2 sigma / (ramp sqrt(N)) over the ramp's N samples before the
fault), the check must say inconclusive, and the case expects that. Must-not-pass: no
fault raised, a fault on a pressure that never reached sigma, pure noise, a flat line.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from mrlab.accuracy import physics
from mrlab.accuracy.case import Case, Expect, Sample
from mrlab.accuracy.rigcsv import write_csv
from mrlab.constants import FAULT_SIGMA_PSI
from mrlab.units import PSI_PA

PSI = PSI_PA
SIGMA_PSI = FAULT_SIGMA_PSI  # C2: the fault level; the check reads its own from the spec
NOISE_PSI = 0.03  # nominal line pressure sensor noise (sigma)
FIT_S = 5.0  # the ramp the crossing can be fitted on (at most; v2 cross_fit_s)
SE_PASS_S, SE_INCONCLUSIVE_S = 1.8e-3, 3.5e-3  # predicted se: below, timed to 5 ms; above, refused (v2: 2.5 ms)
VF = "virtual_fixture"
SI = {"line1": "pa", "line2": "pa", "master_q1": "m", "motor_q1": "m", "ctrl_fault": "1", "ctrl_pressure_loop": "1"}


def predicted_se(ramp_psi_s: float, noise_psi: float, rate_hz: float, ramp_s: float) -> float:
    """Standard error of the crossing time of a straight-line fit ending at the crossing
    (one-sided: 2 sigma / (slope sqrt N)); 0 without noise."""
    n = max(2.0, min(ramp_s, FIT_S) * rate_hz)
    return 2 * noise_psi / (ramp_psi_s * math.sqrt(n))


def _case(i: int, ramp: float, noise_x: float, latency: float, rate: float, loop: bool, *, quick: bool,
          name: str | None = None, **extra) -> Case:
    t_cross = 6.0
    ramp_s = min(t_cross, SIGMA_PSI / ramp)  # from 0 gauge (or the log's start) to sigma
    noise = noise_x * NOISE_PSI
    se = predicted_se(ramp, noise, rate, ramp_s)
    # the logged fault: the first sample at or after the rig raised it
    t_fault_logged = math.ceil(round((t_cross + latency) * rate, 6)) / rate
    t_switch_logged = math.ceil(round((t_cross + latency + 0.005) * rate, 6)) / rate
    truth, status = {}, {}
    lat, sw = t_fault_logged - t_cross, t_switch_logged - t_cross
    if se <= SE_PASS_S:
        truth[f"{VF}.fault_latency"] = Expect(lat, abs_tol=0.005)
        if loop:
            truth[f"{VF}.switch_latency"] = Expect(sw, abs_tol=0.005)
    elif se >= SE_INCONCLUSIVE_S:
        status[f"{VF}.fault_latency"] = "inconclusive"
    else:  # the gate's edge: reported, not held
        truth[f"{VF}.fault_latency"] = Expect(lat, abs_tol=0.005, asserted=False)
    truth[f"{VF}.fault_threshold"] = Expect((SIGMA_PSI + ramp * lat) * PSI, abs_tol=max(0.02, 3 * noise) * PSI)
    if not loop:
        status[f"{VF}.switch_latency"] = "not_applicable"
    region = (f"ramp {'<=0.5' if ramp <= 0.5 else '>0.5'} psi/s, noise {'3x' if noise_x > 1 else '0-1x'}, "
              f"{'<=250' if rate <= 250 else '>250'} Hz")
    return Case(kind="virtual_fixture", name=name or f"fixture-{i:03d}-r{ramp:g}-n{noise_x:g}-l{latency * 1e3:g}ms-{rate:g}hz"
                + ("-loop" if loop else ""), region=region,
                params={"ramp_psi_s": ramp, "noise_psi": noise, "latency_s": latency, "rate_hz": rate, "loop": loop,
                        "t_cross_s": t_cross, "predicted_se_s": se, **extra},
                truth=truth, status=status, quick=quick, seed=3000 + i)


def _cases() -> list[Case]:
    out: list[Case] = []
    ramps, noises, lats, rates = (0.2, 0.4, 1.0, 2.0), (0.0, 1.0, 3.0), (0.0, 0.010, 0.080), (100.0, 500.0, 1000.0, 2000.0)
    quick = {(0.4, 1.0, 0.010), (2.0, 3.0, 0.0), (0.2, 3.0, 0.080), (1.0, 0.0, 0.080)}
    for i, (r, n, lat) in enumerate(itertools.product(ramps, noises, lats)):
        rate = rates[i % len(rates)]
        out.append(_case(i, r, n, lat, rate, loop=bool(i % 2), quick=(r, n, lat) in quick))
    # the log: 0.4 psi/s, 0.03 psi noise, truth 5.000 s... here 6.000 s, a 10 ms switch, 1 kHz
    out.append(_case(100, 0.4, 1.0, 0.010, 1000.0, True, quick=True, name="fixture-issue-0.4psi-s-0.03psi"))
    return out


def _nonsense_cases() -> list[Case]:
    mk = lambda name, how, st: Case(kind="virtual_fixture", name=name, region="must not pass",  # noqa: E731
                                    params={"nonsense": how, "rate_hz": 1000.0}, status=st, quick=True,
                                    must_not_pass=(f"{VF}.fault_threshold", f"{VF}.fault_latency"), seed=3900 + len(name))
    return [
        mk("fixture-no-fault-raised", "no_fault", {f"{VF}.fault_threshold": "fail", f"{VF}.fault_latency": "fail"}),
        mk("fixture-fault-below-sigma", "early", {f"{VF}.fault_threshold": "fail"}),
        mk("fixture-pure-noise", "noise", {}),
        mk("fixture-flat-line", "flat", {}),
    ]


def _signals(p: dict, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    rate = p["rate_hz"]
    t = np.arange(0, 14.0, 1 / rate)
    human = physics.trapezoid(0.01, 4.0, lead_s=0.0)(t) - 0.005
    n = t.size
    how = p.get("nonsense")
    if how is not None:
        noise = physics.noise(rng, n, NOISE_PSI * PSI)
        if how in ("noise", "flat"):
            p_line = noise if how == "noise" else np.full(n, 0.5 * PSI)
            zeros = np.zeros(n)
            return t, {"line1": p_line, "line2": zeros, "master_q1": human, "motor_q1": zeros,
                       "ctrl_fault": zeros, "ctrl_pressure_loop": zeros}
        ramp = np.clip(1.0 + 0.5 * (t - 1.0), 0, None) * PSI  # 0.5 psi/s from 1 psi at t = 1 s: sigma at 5 s
        if how == "no_fault":
            return t, {"line1": ramp + noise, "line2": np.zeros(n), "master_q1": human, "motor_q1": np.zeros(n),
                       "ctrl_fault": np.zeros(n), "ctrl_pressure_loop": np.zeros(n)}
        p = {"ramp_psi_s": 0.5, "noise_psi": NOISE_PSI, "latency_s": -1.0, "rate_hz": rate, "loop": True, "t_cross_s": 5.0}
    ramp_psi_s, t_cross = p["ramp_psi_s"], p["t_cross_s"]
    t_fault = t_cross + p["latency_s"]
    t_sw = t_fault + 0.005
    ramp = SIGMA_PSI + ramp_psi_s * (t - t_cross)
    ramp = np.clip(ramp, 0.0, None)  # at 0 gauge until the push begins
    p_sw = SIGMA_PSI + ramp_psi_s * (t_sw - t_cross)
    line = np.where(t < t_sw, ramp, p_sw * np.exp(-np.clip(t - t_sw, 0, None) / 0.08))  # the loop pulls |P| to 0
    line = (line + physics.noise(rng, n, p["noise_psi"])) * PSI
    fault = (t >= t_fault - 1e-9).astype(float)
    loop = np.where(t >= t_sw - 1e-9, 7.0, 0.0)
    motor = np.where(t >= t_sw, -(human - np.interp(t_sw, t, human)), 0.0)
    cols = {"line1": line, "line2": physics.noise(rng, n, p["noise_psi"] * PSI), "master_q1": human,
            "motor_q1": motor, "ctrl_fault": fault}
    if p["loop"]:
        cols["ctrl_pressure_loop"] = loop
    return t, cols


def cases() -> list[Case]:
    """The fixture grid, the issue's log and the must-not-pass logs."""
    return _cases() + _nonsense_cases()


def generate(case: Case) -> Sample:
    rng = np.random.default_rng(case.seed)
    t, cols = _signals(dict(case.params), rng)
    data = write_csv(t, cols, rng=rng, si_units=SI)
    return Sample(data, f"{case.name}.csv", {"kind": case.kind})
