"""Angulation kinds of the accuracy suite: chirps (A6), staircases (A1-A4) and trapezoids
(A5) through gain + delay + first-order lag (+ resonance) and backlash, with the truth of
each verdict from the model, plus logs that must not pass (wrong kind, noise, steps,
flat lines, a single sine, a disconnected slave)."""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from typing import Any

import numpy as np

from mrlab.accuracy import physics
from mrlab.accuracy.case import Case, Expect, Sample
from mrlab.accuracy.rigcsv import write_csv
from mrlab.constants import ANGULATION_PISTON_AREA_M2
from mrlab.units import FT_M, PSI_PA

NOISE_M = 20e-6  # nominal position sensor noise (sigma), m
NOISE_PA = 0.03 * PSI_PA  # nominal line pressure noise (sigma): 0.03 psi
FT_40_M = 40 * FT_M
RATES_HZ = (100.0, 250.0, 500.0, 1000.0, 2000.0)
PISTON_AREA_M2 = ANGULATION_PISTON_AREA_M2  # G3: the model's piston; the checks read theirs from the spec

FR = "frequency_response"
MT = "motion_transmission"
DT = "dynamic_tracking"
SI = {"master_q1": "m", "master_q2": "m", "slave_q1": "m", "slave_q2": "m", "line1": "pa", "line2": "pa"}


# ------------------------------------------------------------------------------- chirp (A6)

SWEEPS = (  # (f0 Hz, f1 Hz, method, sweep s)
    (0.1, 1.0, "linear", 60.0),
    (0.05, 2.0, "linear", 90.0),
    (0.2, 3.0, "log", 60.0),
    (0.1, 1.0, "log", 60.0),
    (0.1, 1.5, "linear", 45.0),
)


def _chirp_case(i: int, pole: float, delay: float, noise_x: float, sweep: tuple, rate: float, *, quick: bool,
                resonance: float | None = None, tubing_m: float = FT_40_M, name: str | None = None,
                status: dict | None = None) -> Case:
    f0, f1, method, dur = sweep
    line = physics.Line(pole, delay, 1.0, resonance)
    where = "in sweep" if pole <= f1 else "above sweep"
    region = f"pole {where}, noise {'3x' if noise_x > 1 else '0-1x'}" + (", resonance" if resonance else "")
    bw_true = line.bandwidth_hz() if resonance else pole
    return Case(
        kind="chirp",
        name=name or f"chirp-{i:03d}-p{pole:g}-d{delay:g}-n{noise_x:g}-{f0:g}-{f1:g}{method[:3]}-{rate:g}hz"
        + (f"-res{resonance:g}" if resonance else ""),
        region=region,
        params={"pole_hz": pole, "delay_s": delay, "noise_x": noise_x, "f0_hz": f0, "f1_hz": f1, "method": method,
                "sweep_s": dur, "rate_hz": rate, "resonance_hz": resonance, "tubing_length_m": tubing_m,
                "amplitude_m": 10e-3, "axis": "q1" if i % 3 else "q2"},
        truth={f"{FR}.bandwidth": Expect(bw_true, rel_tol=0.05, asserted=resonance is None),
               f"{FR}.delay": Expect(delay, abs_tol=0.010, asserted=resonance is None)},
        status=status or {},
        quick=quick,
        seed=1000 + i,
    )


def _chirp_cases() -> list[Case]:
    out: list[Case] = []
    poles = (0.3, 0.5, 0.8, 1.0, 1.5, 2.0, 3.0)
    delays = (0.0, 0.05, 0.1, 0.2, 0.3)
    noises = (0.0, 1.0, 3.0)
    quick = {(0.3, 0.3, 3.0), (0.5, 0.2, 1.0), (1.0, 0.0, 1.0), (1.5, 0.05, 3.0), (2.0, 0.1, 0.0), (3.0, 0.3, 1.0),
             (0.8, 0.1, 3.0)}
    for i, (p, d, n) in enumerate(itertools.product(poles, delays, noises)):
        out.append(_chirp_case(i, p, d, n, SWEEPS[i % len(SWEEPS)], RATES_HZ[(i // 2) % len(RATES_HZ)],
                               quick=(p, d, n) in quick))
    for j, (res, p) in enumerate(((8.0, 1.0), (15.0, 1.0), (10.0, 2.0))):
        out.append(_chirp_case(200 + j, p, 0.1, 1.0, SWEEPS[0], 1000.0, quick=False, resonance=res))
    # the reports and a rig exactly at spec (A6: 1 Hz, 100 ms over 40 ft): must pass
    out.append(_chirp_case(300, 1.0, 0.10, 1.0, SWEEPS[0], 1000.0, quick=True, name="chirp-at-spec-40ft",
                           status={f"{FR}.bandwidth": "pass", f"{FR}.delay": "pass"}))
    out.append(_chirp_case(301, 1.1, 0.10, 1.0, SWEEPS[0], 1000.0, quick=True, name="chirp-issue-1.1hz-0.10s"))
    out.append(_chirp_case(302, 0.6, 0.25, 1.0, SWEEPS[0], 1000.0, quick=True, name="chirp-issue-0.6hz-0.25s",
                           status={f"{FR}.bandwidth": "fail", f"{FR}.delay": "fail"}))
    return out


def _chirp(case: Case, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    p = case.params
    lead, tail = 2.0, 3.0
    fs = p["rate_hz"]
    t = np.arange(int((lead + p["sweep_s"] + tail) * fs)) / fs
    off_m, off_s = float(rng.uniform(-5e-3, 5e-3)), float(rng.uniform(-5e-3, 5e-3))
    x = physics.chirp(p["f0_hz"], p["f1_hz"], p["sweep_s"], p["amplitude_m"], method=p["method"], lead_s=lead,
                      offset=off_m)
    line = physics.Line(p["pole_hz"], p["delay_s"], 1.0, p.get("resonance_hz"))
    s = line.simulate(t, x) - off_m + off_s
    return t, _axes(p["axis"], x(t), s, rng, p["noise_x"], t.size)


def _axes(axis: str, m: np.ndarray, s: np.ndarray, rng: np.random.Generator, noise_x: float, n: int) -> dict[str, np.ndarray]:
    """Both angulation axes: the excited one, and the other resting (sensor noise only)."""
    other = "q2" if axis == "q1" else "q1"
    sig = NOISE_M * noise_x
    return {
        f"master_{axis}": m + physics.noise(rng, n, sig),
        f"slave_{axis}": s + physics.noise(rng, n, sig),
        f"master_{other}": physics.noise(rng, n, sig) + 1e-3,
        f"slave_{other}": physics.noise(rng, n, sig) - 1e-3,
    }


# ------------------------------------------------------------------------------- staircase (A1-A4)

def _staircase_levels(step_m: float, n_steps: int) -> np.ndarray:
    up = np.arange(0, n_steps + 1) * step_m
    return np.r_[up, up[-2::-1]] - n_steps * step_m / 2


def _staircase_truth(p: Mapping[str, Any]) -> dict[str, Expect]:
    """Settled slave levels from the static model (play with direction gains) at the
    protocol's holds; slopes and Pearson r per direction over the holds of that
    direction's sweeps (from the turning hold on), as the protocol defines them."""
    lv = _staircase_levels(p["step_m"], p["n_steps"])
    s = physics.play(lv, p["dead_zone_m"], gain_up=p["gain_comp"], gain_down=p["gain_tens"])
    n = p["n_steps"]
    up, down = np.arange(0, n + 1), np.arange(n, 2 * n + 1)
    out: dict[str, Expect] = {}
    for label, idx in (("compression", up), ("tension", down)):
        m_, s_ = lv[idx], s[idx]
        slope = np.polyfit(m_, s_, 1)[0]
        r = np.corrcoef(m_, s_)[0, 1]
        out[f"{MT}.slope_{label}"] = Expect(float(slope), abs_tol=0.01)
        out[f"{MT}.pearson_{label}"] = Expect(float(r), abs_tol=0.01)
    out[f"{MT}.dead_zone"] = Expect(p["dead_zone_m"], abs_tol=0.2e-3)
    out[f"{MT}.hold_pressure_peak"] = Expect(p["p_peak_pa"], rel_tol=0.05)
    out[f"{MT}.hold_pressure_settled"] = Expect(p["p_set_pa"], rel_tol=0.05)
    out[f"{MT}.holding_force"] = Expect(p["p_set_pa"] * PISTON_AREA_M2, rel_tol=0.05)
    return out


def _staircase_cases() -> list[Case]:
    out = []
    dzs = (0.0, 1.0e-3, 2.5e-3, 3.5e-3)
    gains = ((0.945, 0.975), (1.0, 1.0), (0.92, 0.99))
    noises = (0.0, 1.0, 3.0)
    quick = {(2.5e-3, (0.945, 0.975), 1.0), (0.0, (1.0, 1.0), 3.0), (3.5e-3, (0.92, 0.99), 0.0), (1.0e-3, (0.945, 0.975), 3.0)}
    for i, (dz, g, nx) in enumerate(itertools.product(dzs, gains, noises)):
        pk, st = ((5.0, 2.3), (3.0, 1.5), (7.0, 3.5))[i % 3]
        p = {"dead_zone_m": dz, "gain_comp": g[0], "gain_tens": g[1], "noise_x": nx, "step_m": 1e-3, "n_steps": 40,
             "hold_s": 1.0, "ramp_s": 0.1, "rate_hz": RATES_HZ[i % len(RATES_HZ)], "pole_hz": (1.0, 2.0, 0.8)[i % 3],
             "delay_s": (0.1, 0.05, 0.2)[i % 3], "p_peak_pa": pk * PSI_PA, "p_set_pa": st * PSI_PA,
             "axis": "q1" if i % 4 else "q2"}
        region = f"dead zone {'0' if dz == 0 else '<= 2.5 mm' if dz <= 2.5e-3 else '> 2.5 mm'}, noise {'3x' if nx > 1 else '0-1x'}"
        out.append(Case("staircase", f"staircase-{i:03d}-dz{dz * 1e3:g}-g{g[0]:g}-{g[1]:g}-n{nx:g}", region, p,
                        _staircase_truth(p), quick=(dz, g, nx) in quick, seed=2000 + i))
    return out


def _staircase_signals(p: Mapping[str, Any], t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noise-free master, slave and line pressure of a staircase (model units: m, Pa)."""
    lv = _staircase_levels(p["step_m"], p["n_steps"])
    x, _ = physics.ramp_steps(lv, hold_s=p["hold_s"], ramp_s=p["ramp_s"])
    tf = np.arange(0.0, t[-1] + 1.0, 1e-3)  # play on a 1 kHz grid of the piecewise-linear master
    u = physics.play(x(tf), p["dead_zone_m"], gain_up=p["gain_comp"], gain_down=p["gain_tens"])
    line = physics.Line(p["pole_hz"], p["delay_s"])
    s = line.simulate(t, lambda tq: np.interp(tq, tf, u))
    # pressure: during each move it rises linearly to +-p_peak (sign of the move), then decays
    # in the hold to +-p_set with a 40 ms time constant
    lead, per = 1.0, p["hold_s"] + p["ramp_s"]
    k = np.floor((t - lead) / per).astype(int)
    tau = t - lead - k * per
    d = np.sign(np.diff(lv))
    kk = np.clip(k, 0, d.size - 1)
    sgn = d[kk]
    prev = np.where(kk > 0, d[np.clip(kk - 1, 0, None)] * p["p_set_pa"], 0.0)
    ramp = prev + (sgn * p["p_peak_pa"] - prev) * np.clip(tau / p["ramp_s"], 0, 1)
    hold = sgn * (p["p_set_pa"] + (p["p_peak_pa"] - p["p_set_pa"]) * np.exp(-(tau - p["ramp_s"]) / 0.04))
    pr = np.where(k < 0, 0.0, np.where(tau < p["ramp_s"], ramp, hold))
    pr = np.where(k >= d.size, sgn * p["p_set_pa"], pr)
    return x(t), s, pr


def _staircase(case: Case, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    p = case.params
    fs = p["rate_hz"]
    dur = 1.0 + 2 * p["n_steps"] * (p["hold_s"] + p["ramp_s"]) + 0.5
    t = np.arange(int(dur * fs)) / fs
    m, s, pr = _staircase_signals(p, t)
    cols = _axes(p["axis"], m, s, rng, p["noise_x"], t.size)
    line = "line1" if p["axis"] == "q1" else "line2"
    other = "line2" if line == "line1" else "line1"
    cols[line] = pr + physics.noise(rng, t.size, NOISE_PA * p["noise_x"])
    cols[other] = physics.noise(rng, t.size, NOISE_PA * p["noise_x"])
    return t, cols


# ------------------------------------------------------------------------------- trapezoid (A5)

def _trapezoid_cases() -> list[Case]:
    out = []
    for i, (pole, delay, nx) in enumerate(itertools.product((0.5, 1.0, 2.0), (0.05, 0.1, 0.2), (0.0, 1.0, 3.0))):
        p = {"pole_hz": pole, "delay_s": delay, "noise_x": nx, "p2p_m": 30e-3, "period_s": 5.0, "periods": 6,
             "rate_hz": RATES_HZ[i % len(RATES_HZ)], "axis": "q1" if i % 2 else "q2"}
        t = np.arange(int((1.0 + 30.0 + 1.0) * 1000)) / 1000.0
        m, s = _trapezoid_signals(p, t)
        e = s - m
        # the ramp lag delay + 1 / (2 pi pole) is reached only when a ramp (1.25 s) lasts
        # several time constants: below 1 Hz it is reported, not asserted
        truth = {f"{DT}.rms_error": Expect(float(np.sqrt(np.mean(e**2))), rel_tol=0.05),
                 f"{DT}.peak_error": Expect(float(np.max(np.abs(e))), abs_tol=0.4e-3),
                 f"{DT}.lag": Expect(delay + 1 / (2 * np.pi * pole), abs_tol=0.010, asserted=pole >= 1.0)}
        out.append(Case("trapezoid", f"trapezoid-{i:03d}-p{pole:g}-d{delay:g}-n{nx:g}",
                        f"pole {pole:g} Hz, noise {'3x' if nx > 1 else '0-1x'}", p, truth,
                        quick=i in (4, 13, 26), seed=3000 + i))
    return out


def _trapezoid_signals(p: Mapping[str, Any], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = physics.trapezoid(p["p2p_m"], p["period_s"])
    return x(t), physics.Line(p["pole_hz"], p["delay_s"]).simulate(t, x)


def _trapezoid(case: Case, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    p = case.params
    fs = p["rate_hz"]
    t = np.arange(int((2.0 + p["periods"] * p["period_s"]) * fs)) / fs
    m, s = _trapezoid_signals(p, t)
    return t, _axes(p["axis"], m, s, rng, p["noise_x"], t.size)


# ------------------------------------------------------------------------------- must not pass

A6_ALL = (f"{FR}.coherence", f"{FR}.bandwidth", f"{FR}.delay")
MT_ALL = tuple(f"{MT}.{n}" for n in ("slope_compression", "slope_tension", "pearson_compression", "pearson_tension",
                                      "dead_zone", "hold_pressure_peak", "hold_pressure_settled", "holding_force"))
DT_ALL = (f"{DT}.rms_error", f"{DT}.peak_error", f"{DT}.lag")

NONSENSE = (  # (name, uploaded as, what the log holds, checks that must not pass)
    ("staircase-as-chirp", "chirp", "staircase", A6_ALL),
    ("steps-as-chirp", "chirp", "steps", A6_ALL),
    ("noise-as-chirp", "chirp", "noise", A6_ALL),
    ("flat-as-chirp", "chirp", "flat", A6_ALL),
    ("sine-as-chirp", "chirp", "sine", A6_ALL),
    ("disconnected-slave-chirp", "chirp", "disconnected", A6_ALL),
    ("chirp-as-staircase", "staircase", "chirp", MT_ALL),
    ("noise-as-staircase", "staircase", "noise", MT_ALL),
    ("flat-as-staircase", "staircase", "flat", MT_ALL),
    ("dead-pressure-sensor-staircase", "staircase", "staircase-dead-line", MT_ALL[5:]),
    ("noise-as-trapezoid", "trapezoid", "noise", DT_ALL),
    ("flat-as-trapezoid", "trapezoid", "flat", DT_ALL),
    ("disconnected-slave-trapezoid", "trapezoid", "disconnected-trapezoid", DT_ALL),
)


def _nonsense_cases() -> list[Case]:
    return [Case(kind, name, "must not pass", {"content": content, "rate_hz": 1000.0, "axis": "q1"},
                 must_not_pass=checks, quick=True, seed=4000 + i)
            for i, (name, kind, content, checks) in enumerate(NONSENSE)]


def _nonsense(case: Case, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    c = case.params["content"]
    fs = case.params["rate_hz"]
    if c in ("staircase", "staircase-dead-line"):
        p = {"dead_zone_m": 1e-3, "gain_comp": 0.95, "gain_tens": 0.97, "noise_x": 1.0, "step_m": 1e-3, "n_steps": 40,
             "hold_s": 1.0, "ramp_s": 0.1, "rate_hz": fs, "pole_hz": 1.0, "delay_s": 0.1,
             "p_peak_pa": 5 * PSI_PA, "p_set_pa": 2.3 * PSI_PA, "axis": "q1"}
        t, cols = _staircase(Case("staircase", "", "", p, seed=case.seed), rng)
        if c == "staircase-dead-line":
            cols["line1"] = physics.noise(rng, t.size, NOISE_PA)
        return t, cols
    t = np.arange(int(65.0 * fs)) / fs
    n = t.size
    line = physics.Line(1.0, 0.1)
    if c == "steps":
        x, _ = physics.ramp_steps(np.array([0.0, 10e-3, -10e-3, 5e-3, 0.0]), hold_s=12.0, ramp_s=0.05)
        m, s = x(t), line.simulate(t, x)
    elif c == "noise":
        m, s = physics.noise(rng, n, 1e-3), physics.noise(rng, n, 1e-3)
    elif c == "flat":
        return t, {"master_q1": np.full(n, 2e-3), "slave_q1": np.full(n, 1.5e-3), "master_q2": np.zeros(n),
                   "slave_q2": np.zeros(n), "line1": np.full(n, 100.0)}
    elif c == "sine":
        x = lambda tq: 10e-3 * np.sin(2 * np.pi * 0.5 * tq)  # noqa: E731
        m, s = x(t), line.simulate(t, x)
    elif c == "disconnected":
        x = physics.chirp(0.1, 1.0, 60.0, 10e-3)
        m, s = x(t), physics.noise(rng, n, NOISE_M) + 3e-3
    elif c == "disconnected-trapezoid":
        m, s = physics.trapezoid(30e-3, 5.0)(t), physics.noise(rng, n, NOISE_M)
    elif c == "chirp":
        x = physics.chirp(0.1, 1.0, 60.0, 10e-3)
        m, s = x(t), line.simulate(t, x)
    else:
        raise ValueError(f"unknown nonsense content {c!r}")
    return t, _axes("q1", m, s, rng, 1.0, n)


# ------------------------------------------------------------------------------- module API

_BUILDERS = {"chirp": _chirp, "staircase": _staircase, "trapezoid": _trapezoid}


def cases() -> list[Case]:
    """Every angulation case: the grids and the must-not-pass logs."""
    return _chirp_cases() + _staircase_cases() + _trapezoid_cases() + _nonsense_cases()


def generate(case: Case) -> Sample:
    """The case's log as rig CSV bytes (units and column order drawn from its seed)."""
    rng = np.random.default_rng(case.seed)
    build = _nonsense if case.must_not_pass else _BUILDERS[case.kind]
    t, cols = build(case, rng)
    data = write_csv(t, cols, rng=rng, si_units=SI)
    meta = {"kind": case.kind, "tubing_length_m": case.params.get("tubing_length_m", FT_40_M)}
    return Sample(data, f"{case.name}.csv", meta)
