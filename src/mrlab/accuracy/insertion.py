"""Needle insertion kinds of the accuracy suite: steps with per-step loss (N1, N4), a
setpoint chirp through a lag + delay line (N2) and push/pull force sweeps with direction
transparencies (N3, N5); plus logs that must not pass (flat lines, noise)."""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from typing import Any

import numpy as np

from mrlab.accuracy import physics
from mrlab.accuracy.case import Case, Expect, Sample
from mrlab.accuracy.rigcsv import write_csv
from mrlab.units import FT_M

IM = "insertion_motion"
IF = "insertion_force"
NOISE_M = 5e-6  # nominal insertion encoder noise (sigma), m
NOISE_N = 0.01  # nominal force sensor noise (sigma), N
LINE_15FT_M = 15 * FT_M
SHORT_LINE_MAX_M = 30 * FT_M  # N3: 'lines up to 30 ft'
RATES_HZ = (100.0, 250.0, 500.0, 1000.0, 2000.0)
SI = {"master_z": "m", "slave_z": "m", "cmd_z": "m", "master_force": "n", "needle_force": "n"}


# ------------------------------------------------------------------------------- steps (N1, N4)

def _step_levels(p: Mapping[str, Any]) -> np.ndarray:
    """Master hold levels: big moves over +-40 mm, back to 0, then small steps up."""
    big = np.array([0.0, 20e-3, 40e-3, 20e-3, 0.0, -20e-3, -40e-3, -20e-3, 0.0])
    small = np.arange(1, p["n_small"] + 1) * p["small_step_m"]
    return np.r_[big, small]


def _slave_levels(p: Mapping[str, Any], lv: np.ndarray) -> np.ndarray:
    """Settled slave levels: every move transmitted at `gain`, a small move (< 1 mm)
    additionally losing the fraction `loss` of its travel (lost to seal compliance)."""
    d = np.diff(lv)
    k = np.where(np.abs(d) < 1e-3, 1.0 - p["loss"], 1.0) * p["gain"]
    return np.r_[0.0, np.cumsum(k * d)]


def _steps_truth(p: Mapping[str, Any]) -> dict[str, Expect]:
    lv = _step_levels(p)
    sl = _slave_levels(p, lv)
    slope = float(np.polyfit(lv, sl, 1)[0])
    loss = 1.0 - p["gain"] * (1.0 - p["loss"])
    return {f"{IM}.motion_ratio": Expect(slope, abs_tol=0.01), f"{IM}.small_step_loss": Expect(loss, abs_tol=0.01)}


def _steps_cases() -> list[Case]:
    out = []
    quick = {(0.98, 0.03, 1.0), (1.0, 0.0, 3.0), (1.02, 0.08, 0.0)}
    for i, (g, loss, nx) in enumerate(itertools.product((0.96, 0.98, 1.0, 1.02), (0.0, 0.03, 0.08), (0.0, 1.0, 3.0))):
        p = {"gain": g, "loss": loss, "noise_x": nx, "small_step_m": 0.2e-3, "n_small": 12, "hold_s": 1.0,
             "ramp_s": 0.1, "big_ramp_s": 1.0, "rate_hz": RATES_HZ[i % len(RATES_HZ)], "pole_hz": 3.0, "delay_s": 0.02}
        out.append(Case("insertion_steps", f"insertion-steps-{i:03d}-g{g:g}-l{loss:g}-n{nx:g}",
                        f"noise {'3x' if nx > 1 else '0-1x'}", p, _steps_truth(p), quick=(g, loss, nx) in quick,
                        seed=5000 + i))
    return out


def _steps(case: Case, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    p = case.params
    lv = _step_levels(p)
    sl = _slave_levels(p, lv)
    # big moves ramp over big_ramp_s, small ones over ramp_s; each then holds
    knots_t, knots_m, knots_s, t = [0.0, 1.0], [lv[0], lv[0]], [sl[0], sl[0]], 1.0
    for a, b, sb in zip(lv[:-1], lv[1:], sl[1:]):
        t += p["big_ramp_s"] if abs(b - a) >= 1e-3 else p["ramp_s"]
        knots_t += [t, t + p["hold_s"]]
        knots_m += [b, b]
        knots_s += [sb, sb]
        t += p["hold_s"]
    kt, km, ks = np.array(knots_t), np.array(knots_m), np.array(knots_s)
    fs = p["rate_hz"]
    tt = np.arange(int((t + 0.5) * fs)) / fs
    line = physics.Line(p["pole_hz"], p["delay_s"])
    s = line.simulate(tt, lambda q: np.interp(q, kt, ks))
    sig = NOISE_M * p["noise_x"]
    return tt, {"master_z": np.interp(tt, kt, km) + physics.noise(rng, tt.size, sig),
                "slave_z": s + physics.noise(rng, tt.size, sig)}


# ------------------------------------------------------------------------------- N2 bandwidth

def _bw_cases() -> list[Case]:
    out = []
    for i, (pole, delay, nx) in enumerate(itertools.product((1.5, 2.25, 3.0, 4.0), (0.0, 0.03), (0.0, 1.0, 3.0))):
        p = {"pole_hz": pole, "delay_s": delay, "noise_x": nx, "f0_hz": 0.2, "f1_hz": (6.0, 8.0)[i % 2],
             "sweep_s": 60.0, "amplitude_m": 2e-3, "rate_hz": (250.0, 500.0, 1000.0, 2000.0)[i % 4],
             "tubing_length_m": LINE_15FT_M}
        out.append(Case("insertion_steps", f"insertion-bw-{i:03d}-p{pole:g}-d{delay:g}-n{nx:g}",
                        f"N2 noise {'3x' if nx > 1 else '0-1x'}", p, {f"{IM}.bandwidth": Expect(pole, rel_tol=0.05)},
                        quick=i in (4, 15), seed=6000 + i))
    return out


def _bw(case: Case, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    p = case.params
    fs = p["rate_hz"]
    t = np.arange(int((p["sweep_s"] + 5.0) * fs)) / fs
    x = physics.chirp(p["f0_hz"], p["f1_hz"], p["sweep_s"], p["amplitude_m"], offset=10e-3)
    z = physics.Line(p["pole_hz"], p["delay_s"]).simulate(t, x)
    sig = NOISE_M * p["noise_x"]
    return t, {"cmd_z": x(t), "slave_z": z + physics.noise(rng, t.size, sig)}


# ------------------------------------------------------------------------------- force (N3, N5)

def _force_truth(p: Mapping[str, Any]) -> dict[str, Expect]:
    long_line = p["tubing_length_m"] > SHORT_LINE_MAX_M
    sfx = "_long_line" if long_line else ""
    # symmetric triangles: push and pull carry equal force energy in any |F| band
    return {f"{IF}.transparency_push{sfx}": Expect(p["push"], abs_tol=0.01),
            f"{IF}.transparency_pull{sfx}": Expect(p["pull"], abs_tol=0.01),
            f"{IF}.sensitivity": Expect((p["push"] + p["pull"]) / 2, abs_tol=0.01)}


def _force_cases() -> list[Case]:
    out = []
    quick = {(0.9, 0.88, 4.572, 1.0), (0.6, 0.55, 12.192, 3.0)}
    for i, (push, pull, length, nx) in enumerate(itertools.product((0.9, 0.6), (0.88, 0.55), (4.572, 9.0, 12.192),
                                                                     (0.0, 1.0, 3.0))):
        p = {"push": push, "pull": pull, "tubing_length_m": length, "noise_x": nx, "amplitude_n": 2.0,
             "period_s": 10.0, "periods": 4, "rate_hz": RATES_HZ[i % len(RATES_HZ)]}
        out.append(Case("insertion_force", f"insertion-force-{i:03d}-{push:g}-{pull:g}-{length:g}m-n{nx:g}",
                        f"{'long' if length > SHORT_LINE_MAX_M else 'short'} line, noise {'3x' if nx > 1 else '0-1x'}",
                        p, _force_truth(p), quick=(push, pull, length, nx) in quick, seed=7000 + i))
    return out


def _force(case: Case, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    p = case.params
    fs = p["rate_hz"]
    t = np.arange(int(p["periods"] * p["period_s"] * fs)) / fs
    ph = (t / p["period_s"]) % 1.0
    fm = p["amplitude_n"] * np.where(ph < 0.25, 4 * ph, np.where(ph < 0.75, 2 - 4 * ph, 4 * ph - 4))
    fn = np.where(fm >= 0, p["push"], p["pull"]) * fm
    sig = NOISE_N * p["noise_x"]
    z = np.cumsum(fm) / fs * 1e-5
    return t, {"master_force": fm + physics.noise(rng, t.size, sig), "needle_force": fn + physics.noise(rng, t.size, sig),
               "master_z": z, "slave_z": z}


# ------------------------------------------------------------------------------- must not pass

IM_ALL = (f"{IM}.motion_ratio", f"{IM}.small_step_loss")
IF_ALL = (f"{IF}.transparency_push", f"{IF}.transparency_pull", f"{IF}.sensitivity")
NONSENSE = (
    ("flat-as-insertion-steps", "insertion_steps", "flat", IM_ALL),
    ("noise-as-insertion-steps", "insertion_steps", "noise", IM_ALL),
    ("disconnected-slave-insertion-steps", "insertion_steps", "disconnected", (f"{IM}.motion_ratio",)),
    ("flat-as-insertion-force", "insertion_force", "flat-force", IF_ALL),
    ("noise-as-insertion-force", "insertion_force", "noise-force", IF_ALL),
    ("disconnected-needle-insertion-force", "insertion_force", "disconnected-force", IF_ALL),
)


def _nonsense_cases() -> list[Case]:
    return [Case(kind, name, "must not pass", {"content": c, "rate_hz": 500.0, "tubing_length_m": 4.572},
                 must_not_pass=checks, quick=True, seed=8000 + i) for i, (name, kind, c, checks) in enumerate(NONSENSE)]


def _nonsense(case: Case, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    c, fs = case.params["content"], case.params["rate_hz"]
    t = np.arange(int(40 * fs)) / fs
    n = t.size
    if c == "flat":
        return t, {"master_z": np.full(n, 5e-3), "slave_z": np.full(n, 4.9e-3)}
    if c == "noise":
        return t, {"master_z": physics.noise(rng, n, 2e-3), "slave_z": physics.noise(rng, n, 2e-3)}
    if c == "disconnected":
        p = {"gain": 1.0, "loss": 0.0, "noise_x": 1.0, "small_step_m": 0.2e-3, "n_small": 12, "hold_s": 1.0,
             "ramp_s": 0.1, "big_ramp_s": 1.0, "rate_hz": fs, "pole_hz": 3.0, "delay_s": 0.02}
        t2, cols = _steps(Case("insertion_steps", "", "", p), rng)
        cols["slave_z"] = physics.noise(rng, t2.size, 0.5e-3)
        return t2, cols
    if c == "flat-force":
        return t, {"master_force": np.full(n, 1.0), "needle_force": np.full(n, 0.9), "master_z": np.zeros(n),
                   "slave_z": np.zeros(n)}
    if c == "noise-force":
        return t, {"master_force": physics.noise(rng, n, 1.5), "needle_force": physics.noise(rng, n, 1.5),
                   "master_z": np.zeros(n), "slave_z": np.zeros(n)}
    if c == "disconnected-force":
        p = {"push": 0.9, "pull": 0.9, "tubing_length_m": 4.572, "noise_x": 1.0, "amplitude_n": 2.0, "period_s": 10.0,
             "periods": 4, "rate_hz": fs}
        t2, cols = _force(Case("insertion_force", "", "", p), rng)
        cols["needle_force"] = physics.noise(rng, t2.size, 0.3)
        return t2, cols
    raise ValueError(f"unknown nonsense content {c!r}")


# ------------------------------------------------------------------------------- module API

def cases() -> list[Case]:
    """Every insertion case: the grids and the must-not-pass logs."""
    return _steps_cases() + _bw_cases() + _force_cases() + _nonsense_cases()


def generate(case: Case) -> Sample:
    """The case's log as rig CSV bytes (units and column order drawn from its seed)."""
    rng = np.random.default_rng(case.seed)
    if case.must_not_pass:
        t, cols = _nonsense(case, rng)
    elif case.name.startswith("insertion-bw"):
        t, cols = _bw(case, rng)
    elif case.kind == "insertion_force":
        t, cols = _force(case, rng)
    else:
        t, cols = _steps(case, rng)
    data = write_csv(t, cols, rng=rng, si_units=SI)
    return Sample(data, f"{case.name}.csv", {"kind": case.kind, "tubing_length_m": case.params.get("tubing_length_m", LINE_15FT_M)})
