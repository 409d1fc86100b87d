"""The protocol library: the paper's experiments (A1-A6, N1-N5, C1-C4) as `Protocol`s.

Axis indices: 0 = q1 (line1), 1 = q2 (line2), 2 = z (line3). Displacements from mid-stroke
in m (schema convention); + on an axis = the master pushing fluid into the line
(compression).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mrlab.constants import FAULT_SIGMA_PA
from mrlab.kinematics import forward_from_mid
from mrlab.protocols import inputs
from mrlab.protocols.base import Builder, Marker, Protocol, Reference, SetupChange
from mrlab.protocols.waveforms import log_chirp, ramp_hold, smoothstep, staircase, trapezoid
from mrlab.units import FT_M


def _lead_in(t: NDArray[np.float64], target: float, ramp_s: float) -> NDArray[np.float64]:
    return target * smoothstep(t / ramp_s)


# --- A1-A4 staircase -------------------------------------------------------------------
def _staircase(t: NDArray[np.float64], p: Mapping[str, Any]) -> Reference:
    ref = Reference.zeros(t)
    ax = int(p["axis"])
    lead = p["lead_s"]
    x = np.where(
        t < lead,
        _lead_in(t, p["start_m"], 0.5 * lead),
        staircase(t, start_m=p["start_m"], step_m=p["step_m"], n_steps=int(p["n_steps"]),
                  period_s=p["period_s"], move_s=p["move_s"], t0_s=lead),
    )
    ref.human[:, ax] = x
    half = int(p["n_steps"]) * p["period_s"]
    ref.markers += [Marker(lead, "staircase compression", half), Marker(lead + half, "staircase tension", half)]
    return ref


def _staircase_duration(p: Mapping[str, Any]) -> float:
    return float(p["lead_s"] + 2 * p["n_steps"] * p["period_s"] + p["tail_s"])


# --- A5 trapezoid -----------------------------------------------------------------------
def _trapezoid(t: NDArray[np.float64], p: Mapping[str, Any]) -> Reference:
    ref = Reference.zeros(t)
    lead = p["lead_s"]
    low, high = -0.5 * p["peak_to_peak_m"], 0.5 * p["peak_to_peak_m"]
    x = np.where(t < lead, _lead_in(t, low, 0.5 * lead), trapezoid(t, low_m=low, high_m=high, period_s=p["period_s"], t0_s=lead))
    ref.human[:, int(p["axis"])] = x
    ref.markers.append(Marker(lead, "trapezoid", p["cycles"] * p["period_s"]))
    return ref


# --- A6 chirp ---------------------------------------------------------------------------
def _chirp(t: NDArray[np.float64], p: Mapping[str, Any]) -> Reference:
    ref = Reference.zeros(t)
    lead = p["lead_s"]
    x = log_chirp(t, f0_hz=p["f0_hz"], f1_hz=p["f1_hz"], sweep_s=p["sweep_s"], amplitude=p["amplitude_m"], t0_s=lead)
    ref.human[:, int(p["axis"])] = x
    for k in range(int(p["sweeps"])):
        ref.markers.append(Marker(lead + k * p["sweep_s"], f"chirp sweep {k + 1} {p['f0_hz']}-{p['f1_hz']} Hz", p["sweep_s"]))
    return ref


# --- N1, N2, N4 insertion motion --------------------------------------------------------
def _insertion_steps(t: NDArray[np.float64], p: Mapping[str, Any]) -> Reference:
    ref = Reference.zeros(t)
    big, hold = p["big_step_m"], p["hold_s"]
    n_big = int(round(p["range_m"] / big))
    pts, tt = [(0.0, 0.0), (1.0, 0.0)], 1.0
    levels = [k * big for k in range(1, n_big + 1)] + [k * big for k in range(n_big - 1, -n_big - 1, -1)] + [
        k * big for k in range(-n_big + 1, 1)]
    for lv in levels:
        tt += p["move_s"]
        pts.append((tt, lv))
        tt += hold
        pts.append((tt, lv))
    t_big_end = tt
    small = p["small_step_m"]
    n_small = int(p["n_small_steps"])
    small_levels = [k * small for k in range(1, n_small + 1)] + [k * small for k in range(n_small - 1, -1, -1)]
    tt += hold
    pts.append((tt, 0.0))
    t_small0 = tt
    for lv in small_levels:
        tt += p["small_move_s"]
        pts.append((tt, lv))
        tt += p["small_hold_s"]
        pts.append((tt, lv))
    t_small_end = tt
    ref.human[:, 2] = ramp_hold(t, pts)
    t_ch = t_small_end + 2.0
    sweep = p["chirp_s"]
    ch = log_chirp(t, f0_hz=p["chirp_f0_hz"], f1_hz=p["chirp_f1_hz"], sweep_s=sweep, amplitude=p["chirp_amplitude_m"],
                   t0_s=t_ch, taper_s=1.0)
    ref.motor_m[:, 2] = np.where(t < t_ch + sweep, ch, 0.0)
    ref.markers += [
        Marker(1.0, "N1 large steps", t_big_end - 1.0),
        Marker(t_small0, "N4 small steps", t_small_end - t_small0),
        Marker(t_ch, "N2 motor chirp", sweep),
    ]
    return ref


def _insertion_steps_duration(p: Mapping[str, Any]) -> float:
    n_big = int(round(p["range_m"] / p["big_step_m"]))
    big = 1.0 + 4 * n_big * (p["move_s"] + p["hold_s"]) + p["hold_s"]
    small = 2 * int(p["n_small_steps"]) * (p["small_move_s"] + p["small_hold_s"])
    return float(big + small + 2.0 + p["chirp_s"] + 1.0)


# --- N3, N5 insertion force -------------------------------------------------------------
def _insertion_force(t: NDArray[np.float64], p: Mapping[str, Any]) -> Reference:
    ref = Reference.zeros(t, human_force=(False, False, True))
    pts, tt = [(0.0, 0.0)], 1.0
    pts.append((tt, 0.0))
    for f in list(p["push_levels_n"]) + [-f for f in p["push_levels_n"]]:
        ref.markers.append(Marker(tt, f"{'push' if f > 0 else 'pull'} {abs(f):g} N", p["ramp_s"] * 2 + p["hold_s"]))
        tt += p["ramp_s"]
        pts.append((tt, f))
        tt += p["hold_s"]
        pts.append((tt, f))
        tt += p["ramp_s"]
        pts.append((tt, 0.0))
        tt += p["rest_s"]
        pts.append((tt, 0.0))
    ref.human[:, 2] = ramp_hold(t, pts)
    return ref


def _insertion_force_duration(p: Mapping[str, Any]) -> float:
    return float(1.0 + 2 * len(p["push_levels_n"]) * (2 * p["ramp_s"] + p["hold_s"] + p["rest_s"]) + 1.0)


# --- C1 collaborative penetration -------------------------------------------------------
def _penetration(t: NDArray[np.float64], p: Mapping[str, Any]) -> Reference:
    ref = Reference.zeros(t)
    v, travel = p["speed_m_s"], p["travel_m"]
    push = travel / v
    trial = p["trial_s"]
    human = np.zeros_like(t)
    motor = np.zeros_like(t)
    for k, f in enumerate(p["osc_hz"]):
        t0 = 1.0 + k * trial
        tau = t - t0
        seg = (tau >= 0) & (tau < trial)
        back = push + p["dwell_s"]
        prof = np.where(tau < push, v * tau, np.where(tau < back, travel, travel * (1 - smoothstep((tau - back) / p["retract_s"]))))
        human = np.where(seg, np.clip(prof, 0.0, travel), human)
        if f > 0:
            win = seg & (tau < back)
            osc = p["osc_amplitude_m"] * np.sin(2 * np.pi * f * np.clip(tau, 0, None)) * smoothstep(tau / 0.05)
            motor = np.where(win, osc, motor)
        ref.setup_changes.append(SetupChange(t0, "membrane_x0_m", p["skin_gap_m"]))
        ref.markers.append(Marker(t0, f"trial osc_hz={f:g}", back))
    ref.human[:, 2] = human
    ref.motor_m[:, 2] = motor
    return ref


# --- C2 virtual fixture -----------------------------------------------------------------
def _virtual_fixture(t: NDArray[np.float64], p: Mapping[str, Any]) -> Reference:
    ref = Reference.zeros(t)
    lead = p["lead_s"]
    w = 2 * np.pi * p["freq_hz"]
    x = p["amplitude_m"] * np.sin(w * np.maximum(t - lead, 0.0)) * smoothstep((t - lead) / 2.0)
    ref.human[:, 0] = x
    ref.human[:, 1] = p["q2_ratio"] * x
    ref.markers.append(Marker(lead, "human master sinusoid; obstacle on q1", t[-1] - lead))
    return ref


# --- C3 angle compensation --------------------------------------------------------------
def _angle_compensation(t: NDArray[np.float64], p: Mapping[str, Any]) -> Reference:
    """Digital reference angles from a smooth actuator-space path (the controller's and
    the validator's reference, `angle_ref_rad`, standing in for the digital joystick's)
    about the pose (`pose_q1_m`, `pose_q2_m` from mid-stroke), both reached over the first
    `lead_s` from rest at mid-stroke, at the speed `path_speed` (a factor on the sines'
    frequencies `freqs_hz`); pose and speed are unpublished, calibrated with the operator's
    drift on C4's four rms (`mrlab.protocols.inputs`, docs/simulator.md C3/C4); the human
    column is the handle path an operator following it intends (the same path).
    How a simulated operator follows it (late, short, drifting) and holds the handles is
    the simulator's operator model (`mrlab.sim.operator`, [operator] in parameters.toml)."""
    ref = Reference.zeros(t)
    rng = np.random.default_rng(int(p["seed"]))
    freqs = np.array(p["freqs_hz"]) * float(p.get("path_speed", 1.0))

    lead = smoothstep(t / p["lead_s"])

    def path(amp: float, ph: NDArray[np.float64]) -> NDArray[np.float64]:
        y: NDArray[np.float64] = sum(np.sin(2 * np.pi * f * t + a) for f, a in zip(freqs, ph))  # freqs non-empty
        return amp * y / len(freqs) * lead

    ph1, ph2 = rng.uniform(0, 2 * np.pi, (2, freqs.size))
    common = path(p["common_m"], ph1)
    diff = path(p["differential_m"], ph2)
    q1r = p["pose_q1_m"] * lead + common + diff
    q2r = p["pose_q2_m"] * lead + common - diff
    fk = forward_from_mid(q1r, q2r)
    ref.angle_ref_rad = np.stack([fk.theta_rad, fk.phi_rad], axis=1)
    ref.human[:, 0] = q1r
    ref.human[:, 1] = q2r
    on = p["feedback_on_s"]
    ref.markers += [Marker(0.0, "open loop: human master only", on), Marker(on, "angle feedback on", t[-1] - on)]
    return ref


ANGULATION_LINE_M = 40 * FT_M  # A6: "100 ms over 40 ft tubing"; A1-A5, C2, C3 on the same bench
INSERTION_LINE_M = 15 * FT_M  # N2: "through a 15 ft line"; N1, N3-N5 (<= 30 ft) and C1 on the same bench
# C1: the needle starts this far from the phantom's surface. C1's "4 mm" is the phantom's
# thickness; its input is a constant 45 mm/s and its phases start with a pre-insertion
# one, so contact comes after the line has settled to that speed: ~4 time constants of
# the insertion line (N2, 2.25 Hz: 70 ms), 0.3 s = 13.5 mm. (At 4 mm the needle met the
# phantom 90 ms into the push, still in the line's start-up transient.)
C1_SKIN_GAP_M = 0.015


def _p(name: str, kind: str, desc: str, ids: Iterable[str], builder: Builder, params: Mapping[str, Any],
       duration: float | Callable[[Mapping[str, Any]], float], setup: Mapping[str, Any] | None = None,
       supervision: Mapping[str, float] | None = None, *, line_m: float) -> Protocol:
    params = dict(params)
    params["duration_s"] = float(duration(params)) if callable(duration) else float(duration)
    return Protocol(name, kind, desc, tuple(ids), params["duration_s"], params, builder, setup or {}, supervision or {},
                    line_length_m=line_m, duration_rule=duration if callable(duration) else None)


PROTOCOLS: list[Protocol] = [
    _p("staircase", "staircase", "Bidirectional staircase, 40 steps of 1 mm each way, human master on q1.",
       ("A1", "A2", "A3", "A4"), _staircase,
       dict(axis=0, start_m=-0.020, step_m=0.001, n_steps=40, period_s=2.0, move_s=0.25, lead_s=4.0, tail_s=2.0),
       _staircase_duration, line_m=ANGULATION_LINE_M),
    _p("trapezoid", "trapezoid", "Trapezoid, 30 mm peak-to-peak, 5 s period, human master on q1.",
       ("A5",), _trapezoid, dict(axis=0, peak_to_peak_m=0.030, period_s=5.0, cycles=6, lead_s=4.0),
       lambda p: p["lead_s"] + p["cycles"] * p["period_s"], line_m=ANGULATION_LINE_M),
    _p("chirp", "chirp", "Logarithmic chirp 0.1-1 Hz, 8 mm amplitude, human master on q1.",
       ("A6",), _chirp, dict(axis=0, f0_hz=0.1, f1_hz=1.0, sweep_s=60.0, sweeps=3, amplitude_m=0.008, lead_s=2.0),
       lambda p: p["lead_s"] + p["sweeps"] * p["sweep_s"], line_m=ANGULATION_LINE_M),
    _p("insertion_steps", "insertion_steps",
       "Insertion axis: +-40 mm in 10 mm steps (N1), 0.2 mm steps (N4), motor master chirp 0.2-8 Hz (N2).",
       ("N1", "N2", "N4"), _insertion_steps,
       dict(range_m=0.040, big_step_m=0.010, move_s=0.5, hold_s=1.5, small_step_m=0.0002, n_small_steps=10,
            small_move_s=0.1, small_hold_s=1.0, chirp_f0_hz=0.2, chirp_f1_hz=8.0, chirp_s=60.0, chirp_amplitude_m=0.002),
       _insertion_steps_duration, line_m=INSERTION_LINE_M),
    _p("insertion_force", "insertion_force",
       "Insertion axis against a load cell: force pushes and pulls 0.25-3 N at the human master (N3, N5).",
       ("N3", "N5"), _insertion_force,
       dict(push_levels_n=(0.25, 0.5, 1.0, 2.0, 3.0), ramp_s=0.5, hold_s=2.0, rest_s=1.0),
       _insertion_force_duration,
       setup={"load": ("none", "none", "spring"), "stiffness_n_m": (0.0, 0.0, 2.0e4), "x0_m": (0.0, 0.0, 0.0)},
       line_m=INSERTION_LINE_M),
    _p("penetration", "penetration",
       "Human master at 45 mm/s into a 4 mm silicone skin phantom; motor master superposes 20 Hz (C1).",
       ("C1",), _penetration,
       dict(osc_hz=(20.0,), speed_m_s=0.045, travel_m=0.030, dwell_s=0.5, retract_s=1.0,
            trial_s=3.0, osc_amplitude_m=0.006, skin_gap_m=C1_SKIN_GAP_M),
       lambda p: 1.0 + len(p["osc_hz"]) * p["trial_s"],
       setup={"load": ("none", "none", "membrane"), "x0_m": (0.0, 0.0, C1_SKIN_GAP_M)}, line_m=INSERTION_LINE_M),
    _p("penetration_baseline", "penetration",
       "Human master at 45 mm/s into a 4 mm silicone skin phantom; unassisted baseline (C1).",
       ("C1",), _penetration,
       dict(osc_hz=(0.0,), speed_m_s=0.045, travel_m=0.030, dwell_s=0.5, retract_s=1.0,
            trial_s=3.0, osc_amplitude_m=0.006, skin_gap_m=C1_SKIN_GAP_M),
       lambda p: 1.0 + len(p["osc_hz"]) * p["trial_s"],
       setup={"load": ("none", "none", "membrane"), "x0_m": (0.0, 0.0, C1_SKIN_GAP_M)}, line_m=INSERTION_LINE_M),
    _p("virtual_fixture", "virtual_fixture",
       "Human master sinusoid on q1/q2 with an obstacle on q1: |P| > 3 psi faults, motors regulate 0 gauge (C2).",
       ("C2",), _virtual_fixture, dict(amplitude_m=0.006, freq_hz=0.1, q2_ratio=0.5, lead_s=1.0),
       30.0,
       setup={"load": ("contact", "none", "none"), "stiffness_n_m": (4000.0, 0.0, 0.0), "x0_m": (0.0035, 0.0, 0.0)},
       supervision={"fault_sigma_pa": FAULT_SIGMA_PA}, line_m=ANGULATION_LINE_M),
    _p("angle_compensation", "angle_compensation",
       "Human master follows a digital angle reference; IMU angle feedback through T^-1 switched on at 57 s (C3, C4).",
       ("C3", "C4"), _angle_compensation,
       dict(seed=7, freqs_hz=(0.031, 0.053, 0.087, 0.13), common_m=0.012, differential_m=0.006, feedback_on_s=57.0, lead_s=3.0,
            **inputs.defaults("angle_compensation")),
       114.0,
       supervision={"angle_feedback": 1.0, "kp_theta": 0.25, "ki_theta": 0.5, "kp_phi": 0.25, "ki_phi": 0.5,
                    "limit_rad": 0.2}, line_m=ANGULATION_LINE_M),
]

_BY_NAME = {p.name: p for p in PROTOCOLS}


def get_protocol(name: str) -> Protocol:
    """The protocol called `name`; ValueError listing the known names otherwise."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown protocol {name!r}; known: {', '.join(_BY_NAME)}") from None
