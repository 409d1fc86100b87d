"""Angle compensation kind (C3, C4) of the accuracy suite: a rig logs its reference needle
angles and the IMU's; the needle follows the reference through a first-order lag plus a
slow disturbance (open loop), and, once the feedback is switched on, with the lag and the
disturbance cut by the loop. Truth: the rms of IMU angle minus reference in the check's
windows (open: before the switch; closed: from switch + settle): the needle's error, of a
set rms per window, with the IMU's white noise on top, sqrt(rms^2 + sigma^2), as C4's
table is measured by the IMU. Held to 5 %.

Grid: error levels (open/closed rms), IMU noise 0-3x nominal (0.1 deg), IMU rate
50-200 Hz, switch from the metadata `angle_feedback_on_s` or a `ctrl_angle_feedback`
column. Must-not-pass: a closed loop worse than the open one, IMU noise unrelated to the
reference, no switch time (inconclusive), a staircase log uploaded as this kind.
"""

from __future__ import annotations

import itertools

import numpy as np

from mrlab.accuracy import physics
from mrlab.accuracy.case import Case, Expect, Sample
from mrlab.accuracy.rigcsv import write_csv

DEG = np.pi / 180
NOISE_DEG = 0.1  # nominal IMU angle noise (sigma)
SETTLE_S = 1.0  # v2 angle_compensation settle_s: the closed window starts this long after the switch
T_ON_S, DUR_S = 57.0, 120.0  # C3: feedback switched on at t = 57 s
AC = "angle_compensation"
SI = {"imu_theta": "rad", "imu_phi": "rad", "imu_theta_ref": "rad", "imu_phi_ref": "rad", "ctrl_angle_feedback": "1",
      "master_q1": "m", "slave_q1": "m"}


def _error(t: np.ndarray, rng: np.random.Generator, rms_open: float, rms_closed: float) -> np.ndarray:
    """A needle angle error of exactly the given rms in the two windows: a slow
    disturbance (~1 Hz band-limited noise with a bias), scaled per window."""
    dt = float(t[1] - t[0])
    k = max(1, int(round(0.5 / dt)))
    e = np.convolve(rng.normal(size=t.size), np.ones(k) / k, mode="same") + 0.3
    ol, cl = t < T_ON_S, t >= T_ON_S + SETTLE_S
    e[ol] *= rms_open / np.sqrt(np.mean(e[ol] ** 2))
    # the settle second carries the open loop's error decaying into the closed one
    s = (t >= T_ON_S) & ~cl
    e[cl] *= rms_closed / np.sqrt(np.mean(e[cl] ** 2))
    e[s] *= rms_open / max(np.sqrt(np.mean(e[s] ** 2)), 1e-12)
    return e


def _case(i: int, ol: tuple, cl: tuple, noise_x: float, rate: float, column_switch: bool, *, quick: bool,
          name: str | None = None, status: dict | None = None) -> Case:
    truth = {}
    sig = noise_x * NOISE_DEG
    for ax, o, c in (("theta", ol[0], cl[0]), ("phi", ol[1], cl[1])):
        mo, mc = np.hypot(o, sig), np.hypot(c, sig)  # what IMU - reference has: error and sensor noise
        truth[f"{AC}.{ax}_rms_closed"] = Expect(float(mc * DEG), rel_tol=0.05)
        # below ~15 % the improvement is within 2 se of 0 against this slow disturbance: the
        # check may call it inconclusive (its coverage gate); measured, not held
        truth[f"{AC}.{ax}_improvement"] = Expect(float(1 - mc / mo), abs_tol=0.02, asserted=bool(1 - mc / mo >= 0.15))
    region = f"IMU noise {'3x' if noise_x > 1 else '0-1x'}, closed rms {'<1' if min(cl) < 1 else '>=1'} deg"
    return Case(kind=AC, name=name or f"comp-{i:03d}-ol{ol[0]:g}-{ol[1]:g}-cl{cl[0]:g}-{cl[1]:g}-n{noise_x:g}-{rate:g}hz"
                + ("-col" if column_switch else "-meta"), region=region,
                params={"ol_deg": list(ol), "cl_deg": list(cl), "noise_deg": noise_x * NOISE_DEG, "rate_hz": rate,
                        "column_switch": column_switch},
                truth=truth, status=status or {}, quick=quick, seed=4000 + i)


def _cases() -> list[Case]:
    out: list[Case] = []
    levels = (((3.81, 2.19), (2.95, 1.17)), ((2.0, 1.5), (0.8, 0.6)), ((6.0, 4.0), (1.5, 1.0)), ((1.2, 1.0), (1.0, 0.9)))
    noises, rates = (0.0, 1.0, 3.0), (50.0, 100.0, 200.0)
    quick = {(0, 1.0), (1, 3.0), (2, 0.0), (3, 1.0)}
    for i, ((li, (ol, cl)), n) in enumerate(itertools.product(enumerate(levels), noises)):
        out.append(_case(i, ol, cl, n, rates[i % 3], column_switch=bool(i % 2), quick=(li, n) in quick))
    # C4's own table: must pass its closed-loop rms rules
    out.append(_case(50, (3.81, 2.19), (2.95, 1.17), 1.0, 100.0, False, quick=True, name="comp-c4-table",
                     status={f"{AC}.theta_rms_closed": "pass", f"{AC}.phi_rms_closed": "pass",
                             f"{AC}.theta_improvement": "pass", f"{AC}.phi_improvement": "pass"}))
    return out


def _nonsense_cases() -> list[Case]:
    def mk(name: str, how: str, kind: str = AC, status: dict | None = None, nmp=("theta_improvement", "phi_improvement")):
        return Case(kind=kind, name=name, region="must not pass", params={"nonsense": how, "rate_hz": 100.0},
                    status=status or {}, must_not_pass=tuple(f"{AC}.{n}" for n in nmp), quick=True, seed=4900 + len(name))
    return [
        mk("comp-closed-worse", "worse", status={f"{AC}.theta_improvement": "fail", f"{AC}.phi_improvement": "fail"}),
        mk("comp-imu-unrelated-noise", "unrelated"),
        mk("comp-no-switch-time", "no_switch", status={f"{AC}.theta_rms_closed": "inconclusive"}),
        mk("comp-staircase-as-compensation", "staircase", status={f"{AC}.theta_rms_closed": "not_applicable"}),
    ]


def _signals(p: dict, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
    rate = p["rate_hz"]
    t = np.arange(0, DUR_S, 1 / rate)
    ref_th = 0.15 * np.sin(2 * np.pi * 0.05 * t)
    ref_ph = 0.45 + 0.08 * np.sin(2 * np.pi * 0.031 * t + 1.0)
    how = p.get("nonsense")
    meta = {"angle_feedback_on_s": T_ON_S}
    if how == "staircase":
        levels = np.repeat(np.arange(10) * 1e-3, int(rate * 2))[: t.size]
        levels = np.r_[levels, np.full(t.size - levels.size, levels[-1])]
        return t, {"master_q1": levels, "slave_q1": levels + physics.noise(rng, t.size, 2e-5)}, meta
    ol, cl = (np.array(p.get("ol_deg", (2.0, 1.0))) * DEG, np.array(p.get("cl_deg", (1.0, 0.5))) * DEG)
    if how == "worse":
        ol, cl = cl, ol
    noise = p.get("noise_deg", NOISE_DEG) * DEG
    e_th = _error(t, rng, ol[0], cl[0])
    e_ph = _error(t, rng, ol[1], cl[1])
    imu_th = ref_th + e_th + physics.noise(rng, t.size, noise)
    imu_ph = ref_ph + e_ph + physics.noise(rng, t.size, noise)
    if how == "unrelated":
        imu_th = rng.normal(0, 0.3, t.size)
        imu_ph = rng.normal(0.4, 0.3, t.size)
    cols = {"imu_theta": imu_th, "imu_phi": imu_ph, "imu_theta_ref": ref_th, "imu_phi_ref": ref_ph}
    if how == "no_switch":
        meta = {}
    elif p.get("column_switch"):
        cols["ctrl_angle_feedback"] = (t >= T_ON_S).astype(float)
        meta = {}
    return t, cols, meta


def cases() -> list[Case]:
    """The compensation grid, C4's table and the must-not-pass logs."""
    return _cases() + _nonsense_cases()


def generate(case: Case) -> Sample:
    rng = np.random.default_rng(case.seed)
    t, cols, meta = _signals(dict(case.params), rng)
    data = write_csv(t, cols, rng=rng, si_units=SI)
    return Sample(data, f"{case.name}.csv", {"kind": case.kind, **meta})
